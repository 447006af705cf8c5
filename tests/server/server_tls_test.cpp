// The real server with TLS (--tls-cert/--tls-key) over 127.0.0.1: HTTPS tiles and API,
// WSS push, a plain-HTTP client refused, a TLS 1.1 client refused, and bad
// certificate files reported at start. The certificate is a self-signed one made here.
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>

#include <boost/asio/ssl.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <cstdio>

#include "live_server.h"

namespace strata::server::live {
namespace {

namespace ssl = net::ssl;
using TlsStream = beast::ssl_stream<beast::tcp_stream>;

/// A self-signed P-256 certificate for CN=127.0.0.1 (also its subjectAltName), written
/// as PEM to `cert` and its key to `key`.
void WriteSelfSigned(const std::string& cert, const std::string& key) {
  EVP_PKEY* pkey = EVP_EC_gen("P-256");
  ASSERT_NE(pkey, nullptr);
  X509* x = X509_new();
  ASSERT_EQ(X509_set_version(x, 2), 1);
  ASN1_INTEGER_set(X509_get_serialNumber(x), 1);
  X509_gmtime_adj(X509_getm_notBefore(x), -60);
  X509_gmtime_adj(X509_getm_notAfter(x), 3600);
  ASSERT_EQ(X509_set_pubkey(x, pkey), 1);
  X509_NAME* name = X509_get_subject_name(x);
  X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC,
                             reinterpret_cast<const unsigned char*>("127.0.0.1"), -1, -1, 0);
  ASSERT_EQ(X509_set_issuer_name(x, name), 1);
  X509_EXTENSION* san = X509V3_EXT_conf_nid(nullptr, nullptr, NID_subject_alt_name,
                                            const_cast<char*>("IP:127.0.0.1"));
  ASSERT_NE(san, nullptr);
  X509_add_ext(x, san, -1);
  X509_EXTENSION_free(san);
  ASSERT_GT(X509_sign(x, pkey, EVP_sha256()), 0);
  FILE* f = std::fopen(cert.c_str(), "w");
  ASSERT_NE(f, nullptr);
  PEM_write_X509(f, x);
  std::fclose(f);
  f = std::fopen(key.c_str(), "w");
  ASSERT_NE(f, nullptr);
  PEM_write_PrivateKey(f, pkey, nullptr, nullptr, 0, nullptr, nullptr);
  std::fclose(f);
  X509_free(x);
  EVP_PKEY_free(pkey);
}

class TlsServer : public LiveServer {
 protected:
  void SetUp() override {
    LiveServer::SetUp();
    cert_ = AuthPath("tls-cert.pem");
    key_ = AuthPath("tls-key.pem");
    WriteSelfSigned(cert_, key_);
  }
  ServerOptions TlsOptions() const {
    ServerOptions o;
    o.tls_cert_file = cert_;
    o.tls_key_file = key_;
    return o;
  }
  /// A client context that trusts only the test's certificate and checks the host.
  ssl::context ClientContext(ssl::context::method m = ssl::context::tls_client) const {
    ssl::context ctx(m);
    ctx.load_verify_file(cert_);
    ctx.set_verify_mode(ssl::verify_peer);
    return ctx;
  }
  /// A TLS connection to the server, handshake done (`ec` gets a failure).
  static void Connect(TlsStream& s, uint16_t port, beast::error_code& ec) {
    beast::get_lowest_layer(s).expires_after(20s);
    beast::get_lowest_layer(s).connect({net::ip::make_address("127.0.0.1"), port}, ec);
    if (ec) return;
    SSL_set1_host(s.native_handle(), "127.0.0.1");
    s.handshake(ssl::stream_base::client, ec);
  }
  std::string cert_, key_;
};

TEST_F(TlsServer, HttpsServesTileJsonAndTilesOnOneKeepAliveConnection) {
  auto server = Start(TlsOptions());
  ASSERT_TRUE(server);
  net::io_context ioc;
  ssl::context ctx = ClientContext();
  TlsStream s(ioc, ctx);
  beast::error_code ec;
  Connect(s, server->port(), ec);
  ASSERT_FALSE(ec) << ec.message();
  beast::flat_buffer buffer;
  auto get = [&](const std::string& target) {
    http::write(s, Request(http::verb::get, target));
    Response r;
    http::read(s, buffer, r);
    return r;
  };
  const Response tj = get("/tiles/dem.json");
  ASSERT_EQ(tj.result_int(), 200) << tj.body();
  const json j = json::parse(tj.body());
  const TileId t = CentreTile(j);
  const Response png = get("/tiles/dem/" + t.ToString() + ".png");
  ASSERT_EQ(png.result_int(), 200);
  EXPECT_EQ(png[http::field::content_type], "image/png");
  EXPECT_EQ(png.body().compare(0, 8, "\x89PNG\r\n\x1a\n", 8), 0);
  // The second time from the response cache: the same bytes over TLS.
  EXPECT_EQ(get("/tiles/dem/" + t.ToString() + ".png").body(), png.body());
  // The same bytes as the plain server's.
  auto plain = Start();
  ASSERT_TRUE(plain);
  Client c(plain->port());
  EXPECT_EQ(c.Get("/tiles/dem/" + t.ToString() + ".png").body(), png.body());
  s.shutdown(ec);  // close_notify both ways
  EXPECT_TRUE(!ec || ec == ssl::error::stream_truncated || ec == net::error::eof) << ec.message();
}

TEST_F(TlsServer, WssSubscriberGetsPongAndAPlainClientGetsNoHttp) {
  auto server = Start(TlsOptions());
  ASSERT_TRUE(server);
  net::io_context ioc;
  ssl::context ctx = ClientContext();
  websocket::stream<TlsStream> ws(ioc, ctx);
  beast::error_code ec;
  Connect(ws.next_layer(), server->port(), ec);
  ASSERT_FALSE(ec) << ec.message();
  websocket::response_type res;
  ws.set_option(websocket::stream_base::decorator(
      [](websocket::request_type& r) { r.set(http::field::sec_websocket_protocol, "strata.v1"); }));
  ws.handshake(res, "127.0.0.1", "/ws", ec);
  ASSERT_FALSE(ec) << ec.message();
  EXPECT_EQ(res[http::field::sec_websocket_protocol], "strata.v1");
  ws.write(net::buffer(std::string(R"({"type":"ping"})")));
  beast::flat_buffer b;
  ws.read(b);
  EXPECT_EQ(json::parse(beast::buffers_to_string(b.data()))["type"], "pong");
  ws.close(websocket::close_code::normal, ec);

  // Plain HTTP to the TLS port: no HTTP answer, the connection is closed.
  Client plain(server->port(), 10s);
  plain.WriteRaw("GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n");
  beast::error_code read_ec;
  const Response r = plain.Read(&read_ec);
  EXPECT_TRUE(read_ec) << "got an HTTP answer: " << r.result_int();
}

TEST_F(TlsServer, RefusesTls11AndReportsBadCertificateFiles) {
  auto server = Start(TlsOptions());
  ASSERT_TRUE(server);
  {
    net::io_context ioc;
    ssl::context ctx = ClientContext(ssl::context::tlsv11_client);
    SSL_CTX_set_security_level(ctx.native_handle(), 0);  // let the client offer TLS 1.1
    TlsStream s(ioc, ctx);
    beast::error_code ec;
    Connect(s, server->port(), ec);
    EXPECT_TRUE(ec) << "a TLS 1.1 handshake succeeded";
  }
  {  // A client that does not trust the certificate refuses it (nothing is served).
    net::io_context ioc;
    ssl::context ctx(ssl::context::tls_client);
    ctx.set_verify_mode(ssl::verify_peer);
    TlsStream s(ioc, ctx);
    beast::error_code ec;
    Connect(s, server->port(), ec);
    EXPECT_TRUE(ec);
  }
  ServerOptions o = TlsOptions();
  o.store_dir = Store();
  o.bind = "127.0.0.1:0";
  o.tls_key_file = AuthPath("no-such-key.pem");
  auto missing = Server::Start(o);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().message.find("--tls-key"), std::string::npos)
      << missing.error().message;
  o.tls_key_file = cert_;  // a certificate where the key should be
  auto wrong = Server::Start(o);
  ASSERT_FALSE(wrong.ok());
  EXPECT_NE(wrong.error().message.find("--tls-key"), std::string::npos) << wrong.error().message;
  o.tls_key_file.clear();
  auto half = Server::Start(o);
  ASSERT_FALSE(half.ok());
  EXPECT_NE(half.error().message.find("both"), std::string::npos) << half.error().message;
}

}  // namespace
}  // namespace strata::server::live
