// strata::client::Client: one keep-alive HTTP/1.1 connection over Beast, with every
// operation asynchronous underneath so that beast::tcp_stream's timeouts apply.
#include "strata/client/client.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <cctype>
#include <charconv>

#include "beast_run.h"

namespace strata::client {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;

// ------------------------------------------------------------------------------ Endpoint

Result<Endpoint> Endpoint::Parse(std::string_view url) {
  auto bad = [&](const std::string& why) {
    return MakeError(ErrorCode::kInvalidArgument, "server URL '" + std::string(url) + "': " + why);
  };
  constexpr std::string_view kHttp = "http://";
  if (url.starts_with("https://"))
    return bad("https is not spoken by this client; terminate TLS in front of it (SECURITY.md)");
  if (!url.starts_with(kHttp)) return bad("must start with http://");
  std::string_view rest = url.substr(kHttp.size());
  if (rest.find_first_of("?#") != std::string_view::npos) return bad("no query or fragment");
  const size_t slash = rest.find('/');
  std::string_view authority = rest.substr(0, slash);
  std::string_view path = slash == std::string_view::npos ? "" : rest.substr(slash);
  if (authority.find('@') != std::string_view::npos)
    return bad("no user:password@ (pass a token instead)");
  Endpoint e;
  std::string_view port;
  if (authority.starts_with("[")) {
    const size_t close = authority.find(']');
    if (close == std::string_view::npos) return bad("unclosed [ in the host");
    e.host = std::string(authority.substr(1, close - 1));
    std::string_view after = authority.substr(close + 1);
    if (!after.empty()) {
      if (after[0] != ':') return bad("junk after the IPv6 host");
      port = after.substr(1);
    }
  } else {
    const size_t colon = authority.rfind(':');
    e.host = std::string(authority.substr(0, colon));
    if (colon != std::string_view::npos) port = authority.substr(colon + 1);
  }
  if (e.host.empty()) return bad("no host");
  if (!port.empty()) {
    unsigned p = 0;
    const auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), p);
    if (ec != std::errc() || end != port.data() + port.size() || p == 0 || p > 65535)
      return bad("port '" + std::string(port) + "' is not 1..65535");
    e.port = std::string(port);
  }
  while (path.ends_with('/')) path.remove_suffix(1);
  e.prefix = std::string(path);
  return e;
}

std::string Endpoint::Url() const {
  const bool v6 = host.find(':') != std::string::npos;
  return "http://" + (v6 ? "[" + host + "]" : host) + ":" + port + prefix;
}

std::string QueryEscape(std::string_view s) {
  static constexpr char kHex[] = "0123456789ABCDEF";
  std::string out;
  for (const unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~') {
      out += static_cast<char>(c);
    } else {
      out += '%';
      out += kHex[c >> 4];
      out += kHex[c & 15];
    }
  }
  return out;
}

std::string Response::ErrorText() const {
  const json j = json::parse(body, nullptr, false);
  if (j.is_object() && j.contains("error")) {
    const json& e = j["error"];
    if (e.is_object() && e.contains("message") && e["message"].is_string())
      return e["message"].get<std::string>();
    if (e.is_string()) return e.get<std::string>();
  }
  return "HTTP " + std::to_string(status);
}

// ---------------------------------------------------------------------------- Connection

struct Client::Connection {
  net::io_context ioc;
  beast::tcp_stream stream{ioc};
  beast::flat_buffer buffer;
  bool open = false;

  void Close() {
    beast::error_code ignored;
    stream.socket().shutdown(tcp::socket::shutdown_both, ignored);
    stream.close();
    buffer.clear();
    open = false;
  }
};

Client::Client(Endpoint endpoint, ClientOptions options)
    : endpoint_(std::move(endpoint)),
      options_(std::move(options)),
      conn_(std::make_unique<Connection>()) {}
Client::~Client() {
  if (conn_ && conn_->open) conn_->Close();
}
Client::Client(Client&&) noexcept = default;
Client& Client::operator=(Client&&) noexcept = default;

Result<Response> Client::GetOnce(std::string_view target, std::string_view if_none_match,
                                 bool* fresh) {
  Connection& c = *conn_;
  const std::string url = endpoint_.Url() + std::string(target);
  auto fail = [&](const char* what, const beast::error_code& ec) {
    c.Close();
    return MakeError(ErrorCode::kIo, "GET " + url + ": " + what + ": " + ec.message());
  };
  *fresh = !c.open;
  if (!c.open) {
    tcp::resolver resolver(c.ioc);
    beast::error_code ec;
    const auto results = resolver.resolve(endpoint_.host, endpoint_.port, ec);
    if (ec) return fail("resolve", ec);
    c.stream.expires_after(options_.timeout);
    ec = detail::Run(c.ioc, [&](auto done) { c.stream.async_connect(results, done); });
    if (ec) return fail("connect", ec);
    c.stream.socket().set_option(tcp::no_delay(true), ec);
    c.open = true;
  }
  http::request<http::empty_body> req{http::verb::get, endpoint_.prefix + std::string(target), 11};
  const bool default_port = endpoint_.port == "80";
  req.set(http::field::host, default_port ? endpoint_.host : endpoint_.host + ":" + endpoint_.port);
  req.set(http::field::user_agent, "strata-client/1");
  req.keep_alive(true);
  if (!options_.token.empty()) req.set(http::field::authorization, "Bearer " + options_.token);
  if (!if_none_match.empty()) req.set(http::field::if_none_match, std::string(if_none_match));

  c.stream.expires_after(options_.timeout);
  auto ec = detail::Run(c.ioc, [&](auto done) { http::async_write(c.stream, req, done); });
  if (ec) return fail("write", ec);
  http::response_parser<http::string_body> parser;
  parser.body_limit(options_.max_body_bytes);
  c.stream.expires_after(options_.timeout);
  ec = detail::Run(c.ioc, [&](auto done) { http::async_read(c.stream, c.buffer, parser, done); });
  if (ec) {
    if (ec == http::error::body_limit)
      return MakeError(ErrorCode::kIo, "GET " + url + ": the answer is larger than " +
                                           std::to_string(options_.max_body_bytes) + " bytes");
    return fail("read", ec);
  }
  auto res = parser.release();
  Response out;
  out.status = static_cast<int>(res.result_int());
  out.etag = std::string(res[http::field::etag]);
  out.content_type = std::string(res[http::field::content_type]);
  out.cache_control = std::string(res[http::field::cache_control]);
  out.body = std::move(res.body());
  if (!res.keep_alive()) c.Close();
  return out;
}

Result<Response> Client::Get(std::string_view target, std::string_view if_none_match) {
  if (std::string why; !options_.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "client options: " + why);
  if (target.empty() || target[0] != '/')
    return MakeError(ErrorCode::kInvalidArgument,
                     "request target '" + std::string(target) + "' must start with /");
  bool fresh = false;
  auto r = GetOnce(target, if_none_match, &fresh);
  // A reused connection the server closed while idle: one retry on a new one (GET is
  // idempotent). A new connection's failure is final.
  if (!r && !fresh) r = GetOnce(target, if_none_match, &fresh);
  return r;
}

Result<json> Client::GetJson(std::string_view target) {
  auto r = Get(target);
  if (!r) return r.error();
  if (r->status < 200 || r->status > 299) {
    const ErrorCode code = r->status == 404                       ? ErrorCode::kNotFound
                           : r->status == 400                     ? ErrorCode::kInvalidArgument
                           : r->status == 401 || r->status == 403 ? ErrorCode::kConflict
                                                                  : ErrorCode::kIo;
    return MakeError(code, "GET " + endpoint_.Url() + std::string(target) + ": " +
                               std::to_string(r->status) + ": " + r->ErrorText());
  }
  json j = json::parse(r->body, nullptr, false);
  if (j.is_discarded())
    return MakeError(ErrorCode::kCorrupt,
                     "GET " + endpoint_.Url() + std::string(target) + ": the answer is not JSON");
  return j;
}

Result<std::vector<json>> Client::Versions(int64_t after) {
  std::vector<json> out;
  for (;;) {
    auto page = GetJson("/api/v1/versions?after=" + std::to_string(after) + "&limit=500");
    if (!page) return page.error();
    if (!page->contains("versions") || !(*page)["versions"].is_array())
      return MakeError(ErrorCode::kCorrupt, "/api/v1/versions: no versions array");
    for (auto& v : (*page)["versions"]) out.push_back(std::move(v));
    const json& next = (*page)["next_after"];
    if (!next.is_number_integer() || next.get<int64_t>() <= after) break;
    after = next.get<int64_t>();
  }
  return out;
}

Result<int64_t> Client::Latest() {
  auto h = GetJson("/healthz");
  if (!h) return h.error();
  const json& v = (*h)["latest_version"];
  if (!v.is_number_integer()) return MakeError(ErrorCode::kCorrupt, "/healthz: no latest_version");
  return v.get<int64_t>();
}

}  // namespace strata::client
