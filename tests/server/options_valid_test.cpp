// IsValid of the server's options (ServerOptions, ServiceOptions, TicketOptions): the
// defaults pass, a bad value is refused naming its field, and Server::Start and
// TileService::Open refuse what IsValid refuses before they open the store.
#include <gtest/gtest.h>

#include <chrono>
#include <string>

#include "../options_check.h"
#include "strata/server/auth.h"
#include "strata/server/http_server.h"
#include "strata/server/tile_service.h"

namespace strata::server {
namespace {

using ::strata::testing::ExpectValid;
using ::strata::testing::kNaN;

using namespace std::chrono_literals;

ServerOptions WithStore(const std::string& store = "store") {
  ServerOptions o;
  o.store_dir = store;
  return o;
}

TEST(OptionsValid, DefaultsAreValid) {
  ExpectValid(ServiceOptions{});
  ExpectValid(TicketOptions{});
  ExpectValid(WithStore());  // store_dir has no default
  EXPECT_FALSE(ServerOptions{}.IsValid(nullptr));
}

TEST(OptionsValid, ServerOptions) {
  ServerOptions o = WithStore();
  o.threads = 0;  // strata serve --threads: [1, 256]
  EXPECT_REFUSED(o, "threads must be in [1, 256]");
  o.threads = 257;
  EXPECT_REFUSED(o, "threads");
  o = WithStore("");
  EXPECT_REFUSED(o, "store_dir");
  o = WithStore();
  o.bind = "8080";
  EXPECT_REFUSED(o, "bind");
  o = WithStore();
  o.tls_cert_file = "cert.pem";
  EXPECT_REFUSED(o, "tls_key_file");
  o = WithStore();
  o.ws_queue_messages = 0;
  EXPECT_REFUSED(o, "ws_queue_messages");
  o = WithStore();
  o.read_timeout = 0ms;
  EXPECT_REFUSED(o, "read_timeout");
  o = WithStore();
  o.poll_interval = -1ms;
  EXPECT_REFUSED(o, "poll_interval");
  o = WithStore();
  o.max_header_bytes = 0;
  EXPECT_REFUSED(o, "max_header_bytes");
  // A subscriber dropped as soon as its queue is full is a setting, not an error.
  o = WithStore();
  o.ws_stall_timeout = 0ms;
  ExpectValid(o);
  // Start refuses before it opens the store.
  o = WithStore("/nonexistent/store");
  o.max_connections = 0;
  auto s = Server::Start(o);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(s.error().message.find("max_connections"), std::string::npos) << s.error().message;
}

TEST(OptionsValid, ServiceOptions) {
  ServiceOptions o;
  o.store_handles = 0;
  EXPECT_REFUSED(o, "store_handles");
  o = {};
  o.diff_cache_entries = 0;
  EXPECT_REFUSED(o, "diff_cache_entries");
  auto t = TileService::Open("/nonexistent/store", o);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(t.error().message.find("diff_cache_entries"), std::string::npos) << t.error().message;
}

TEST(OptionsValid, TicketOptions) {
  TicketOptions o;
  o.lifetime = 0ms;
  EXPECT_REFUSED(o, "lifetime");
  o.lifetime = std::chrono::milliseconds::max();
  EXPECT_REFUSED(o, "lifetime");
  o = {};
  o.max_tickets = 0;
  EXPECT_REFUSED(o, "max_tickets");
}

}  // namespace
}  // namespace strata::server
