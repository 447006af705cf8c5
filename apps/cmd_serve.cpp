// `strata serve` and `strata token add`.
#include <cstdio>
#include <memory>

#include "commands.h"
#include "strata/server/auth.h"
#include "strata/server/http_server.h"

namespace strata::apps {

void RegisterServeCommands(CLI::App& app) {
  auto o = std::make_shared<server::ServerOptions>();
  auto* serve = app.add_subcommand(
      "serve",
      "Serve a store over HTTP + WebSocket: DEM, mesh and diff tiles, TileJSON, versions, "
      "diffs, verification, change push (WS /ws) and ingest (POST /api/v1/ingest). Routes: "
      "README.md. Stops gracefully on SIGINT/SIGTERM.");
  serve->add_option("--store", o->store_dir, "store directory")->required();
  serve->add_option("--bind", o->bind, "host:port to listen on (port 0: any free port)")
      ->capture_default_str();
  serve->add_option("--threads", o->threads, "I/O threads")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  serve->add_option("--auth", o->auth_file,
                    "token file (strata token add); without it reads are open and ingest is "
                    "refused");
  serve->add_option("--web", o->web_dir, "directory of the web app to serve at /");
  serve->add_option("--public-url", o->public_url,
                    "base of the absolute URLs in TileJSON (default: http://<Host> for an "
                    "allowed Host, else the bound address)");
  serve->add_option("--allowed-host", o->allowed_hosts,
                    "a Host header value (host:port) TileJSON URLs may be built from, besides "
                    "the loopback names and the bound address (repeatable)");
  auto* cert = serve->add_option("--tls-cert", o->tls_cert_file,
                                 "PEM certificate chain: serve HTTPS and WSS (TLS 1.2+)");
  auto* key = serve->add_option("--tls-key", o->tls_key_file, "PEM private key of --tls-cert");
  cert->needs(key);
  key->needs(cert);
  serve->callback([o] {
    auto r = server::Server::Run(*o, [&](uint16_t port) {
      const auto colon = o->bind.rfind(':');
      std::printf("strata: serving %s on %s://%s:%u/ (Ctrl-C stops)\n", o->store_dir.c_str(),
                  o->tls_cert_file.empty() ? "http" : "https", o->bind.substr(0, colon).c_str(),
                  port);
      std::fflush(stdout);
    });
    Unwrap(std::move(r));
    std::printf("strata: stopped\n");
  });

  auto* token = app.add_subcommand("token", "Manage the server's access tokens");
  token->require_subcommand(1);
  auto file = std::make_shared<std::string>();
  auto name = std::make_shared<std::string>();
  auto role = std::make_shared<std::string>("read");
  auto* add = token->add_subcommand(
      "add", "Add (or rotate) a token: prints it once; the file keeps only its SHA-256");
  add->add_option("--file", *file, "token file (created if missing)")->required();
  add->add_option("--name", *name, "who the token is for")->required();
  add->add_option("--role", *role, "read, ingest or admin")
      ->check(CLI::IsMember({"read", "ingest", "admin"}))
      ->capture_default_str();
  add->callback([file, name, role] {
    const auto r = server::ParseRole(*role);
    const std::string t = Unwrap(server::AddToken(*file, *name, *r));
    std::printf("%s\n", t.c_str());
    std::fprintf(stderr, "strata: token '%s' (%s) added to %s; it is shown only now\n",
                 name->c_str(), role->c_str(), file->c_str());
  });
}

}  // namespace strata::apps
