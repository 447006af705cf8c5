// The server's lifecycle and its listener: the event loops, the acceptor, the poller of
// committed versions, the slow routes' pool, start, graceful stop and the signals (after
// Beast's example/websocket/server/chat-multi, Boost 1.74). One HTTP connection is
// http_session.h, one WebSocket subscriber ws_session.h, a live ingest ws_ingest.cpp.
#include "strata/server/http_server.h"

#include <arpa/inet.h>
#include <ifaddrs.h>
#include <netinet/in.h>
#include <unistd.h>

#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/thread_pool.hpp>
#include <csignal>
#include <mutex>
#include <thread>

#include "http_session.h"

namespace strata::server {

using namespace http_session;

struct Server::Impl {
  /// One event loop per thread, each run by its own thread: a connection lives on one
  /// loop, so its handlers never run concurrently (the loop is its strand) and the
  /// loop's response cache needs no lock. The first loop also accepts and polls.
  struct Loop {
    net::io_context ioc{1};
    // Keeps the thread in run() until Stop()'s ioc.stop(): an ingest on the writer thread
    // holds no I/O, and its answer is posted back to the session when it is done.
    net::executor_work_guard<net::io_context::executor_type> work{ioc.get_executor()};
    ResponseCache cache{size_t{64} << 20};
  };
  std::vector<std::unique_ptr<Loop>> loops;
  size_t next_loop = 0;
  std::shared_ptr<SharedState> state;
  std::unique_ptr<net::ssl::context> tls;  ///< null: plain HTTP
  std::unique_ptr<tcp::acceptor> acceptor;
  std::unique_ptr<net::steady_timer> poll_timer, accept_retry;
  std::vector<std::thread> threads;
  std::mutex stopper_mu;
  std::thread stopper;  ///< Stop()'s grace period; joined by Wait()
  std::atomic<bool> stopped{false};
  uint16_t port = 0;
  // The slow routes (Route::slow). Last, so that it is joined before anything else goes.
  net::thread_pool slow_pool{2};

  explicit Impl(int n) {
    for (int i = 0; i < std::max(1, n); ++i) loops.push_back(std::make_unique<Loop>());
    acceptor = std::make_unique<tcp::acceptor>(loops[0]->ioc);
    poll_timer = std::make_unique<net::steady_timer>(loops[0]->ioc);
    accept_retry = std::make_unique<net::steady_timer>(loops[0]->ioc);
  }
  ~Impl() {
    // The sockets and timers before their loops.
    acceptor.reset();
    poll_timer.reset();
    accept_retry.reset();
  }

  void Accept() {
    Loop& loop = *loops[next_loop];
    next_loop = (next_loop + 1) % loops.size();
    acceptor->async_accept(loop.ioc, [this, &loop](beast::error_code ec, tcp::socket s) {
      if (!acceptor->is_open() || state->stopping) return;  // closed by Stop()
      if (ec) {
        // Out of file descriptors or a connection reset before accept: try again shortly,
        // never stop accepting.
        accept_retry->expires_after(std::chrono::milliseconds(50));
        accept_retry->async_wait([this](beast::error_code e) {
          if (!e) Accept();
        });
        return;
      }
      if (state->connections.load() >= state->options.max_connections) {
        beast::error_code ignored;
        s.close(ignored);  // over the limit: refused at once
      } else {
        // Answers are whole writes: nothing to gain from Nagle's delay, and a small write
        // (a 304, a TLS record) would wait for the client's delayed ACK.
        beast::error_code ignored;
        s.set_option(tcp::no_delay(true), ignored);
        s.set_option(net::socket_base::send_buffer_size(state->options.socket_send_buffer_bytes),
                     ignored);
        ++state->connections;
        if (tls)
          std::make_shared<HttpSession<TlsStream>>(std::move(s), *tls, state, &loop.cache)->Run();
        else
          std::make_shared<HttpSession<beast::tcp_stream>>(std::move(s), state, &loop.cache)->Run();
      }
      Accept();
    });
  }

  void Poll() {
    poll_timer->expires_after(state->options.poll_interval);
    poll_timer->async_wait([this](beast::error_code ec) {
      if (ec || state->stopping) return;
      state->subscribers.PollAndBroadcast(*state->service);
      Poll();
    });
  }
};

namespace {

/// The Host values the server builds absolute URLs from (HandlerContext::public_url): the
/// configured ones, the loopback names and the bound address, at the bound port; others
/// get URLs at the bound address (127.0.0.1 when it is a wildcard).
void AllowHosts(HandlerContext& ctx, const std::vector<std::string>& configured,
                const net::ip::address& bound, uint16_t port) {
  const std::string p = ":" + std::to_string(port);
  auto name = [&](const net::ip::address& a) {
    return a.is_v6() ? "[" + a.to_string() + "]" + p : a.to_string() + p;
  };
  for (std::string h : configured) {
    for (char& c : h) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    ctx.allowed_hosts.push_back(h);
  }
  for (const char* loopback : {"127.0.0.1", "localhost", "[::1]"})
    ctx.allowed_hosts.push_back(loopback + p);
  const std::string scheme = ctx.tls ? "https://" : "http://";
  if (bound.is_unspecified()) {
    // Every address of this machine is bound: a Host naming one of them (or the machine's
    // name), as a browser on the network sends, is this server.
    ifaddrs* list = nullptr;
    if (::getifaddrs(&list) == 0) {
      for (ifaddrs* i = list; i; i = i->ifa_next) {
        if (!i->ifa_addr) continue;
        char text[INET6_ADDRSTRLEN] = {};
        if (i->ifa_addr->sa_family == AF_INET) {
          ::inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(i->ifa_addr)->sin_addr, text,
                      sizeof text);
          ctx.allowed_hosts.push_back(text + p);
        } else if (i->ifa_addr->sa_family == AF_INET6) {
          ::inet_ntop(AF_INET6, &reinterpret_cast<sockaddr_in6*>(i->ifa_addr)->sin6_addr, text,
                      sizeof text);
          ctx.allowed_hosts.push_back("[" + std::string(text) + "]" + p);
        }
      }
      ::freeifaddrs(list);
    }
    char host[256] = {};
    if (::gethostname(host, sizeof host - 1) == 0 && host[0]) {
      std::string h = host;
      for (char& c : h) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      ctx.allowed_hosts.push_back(h + p);
    }
    ctx.default_base = scheme + "127.0.0.1" + p;
  } else {
    ctx.allowed_hosts.push_back(name(bound));
    ctx.default_base = scheme + name(bound);
  }
  // On the scheme's default port a Host comes without one.
  if (port == (ctx.tls ? 443 : 80)) {
    const size_t n = ctx.allowed_hosts.size();
    for (size_t i = 0; i < n; ++i) {
      const std::string& h = ctx.allowed_hosts[i];
      if (h.size() > p.size() && h.compare(h.size() - p.size(), p.size(), p) == 0)
        ctx.allowed_hosts.push_back(h.substr(0, h.size() - p.size()));
    }
  }
}

}  // namespace

Server::Server(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}
Server::~Server() {
  Stop();
  Wait();
}

Result<std::unique_ptr<Server>> Server::Start(const ServerOptions& options) {
  if (std::string why; !options.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "server options: " + why);
  // Past a file-size limit (ulimit -f) a staged upload's write fails with EFBIG (answered
  // 507) instead of the signal ending the process.
  std::signal(SIGXFSZ, SIG_IGN);
  auto state = SharedState::Make(options);
  if (!state) return state.error();
  auto impl = std::make_shared<Impl>(options.threads);
  impl->state = *state;
  impl->state->run_slow = [raw = impl.get()](std::function<void()> job) {
    net::post(raw->slow_pool, std::move(job));
  };
  if (!options.tls_cert_file.empty()) {
    impl->tls = std::make_unique<net::ssl::context>(net::ssl::context::tls_server);
    impl->tls->set_options(net::ssl::context::default_workarounds | net::ssl::context::no_sslv2 |
                           net::ssl::context::no_sslv3 | net::ssl::context::no_tlsv1 |
                           net::ssl::context::no_tlsv1_1 | net::ssl::context::single_dh_use);
    beast::error_code tec;
    impl->tls->use_certificate_chain_file(options.tls_cert_file, tec);
    if (tec)
      return MakeError(ErrorCode::kInvalidArgument,
                       "--tls-cert " + options.tls_cert_file + ": " + tec.message());
    impl->tls->use_private_key_file(options.tls_key_file, net::ssl::context::pem, tec);
    if (tec)
      return MakeError(ErrorCode::kInvalidArgument,
                       "--tls-key " + options.tls_key_file + ": " + tec.message());
  }
  const auto colon = options.bind.rfind(':');
  if (colon == std::string::npos)
    return MakeError(ErrorCode::kInvalidArgument, "--bind must be host:port, not " + options.bind);
  beast::error_code ec;
  const auto address = net::ip::make_address(options.bind.substr(0, colon), ec);
  int port = -1;
  try {
    port = std::stoi(options.bind.substr(colon + 1));
  } catch (...) {
  }
  if (ec || port < 0 || port > 65535)
    return MakeError(ErrorCode::kInvalidArgument, "--bind: bad address " + options.bind);
  const tcp::endpoint ep(address, static_cast<uint16_t>(port));
  impl->acceptor->open(ep.protocol(), ec);
  if (!ec) impl->acceptor->set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor->bind(ep, ec);
  if (!ec) impl->acceptor->listen(net::socket_base::max_listen_connections, ec);
  if (ec)
    return MakeError(ErrorCode::kIo, "cannot listen on " + options.bind + ": " + ec.message());
  impl->port = impl->acceptor->local_endpoint().port();
  impl->state->context.tls = impl->tls != nullptr;
  AllowHosts(impl->state->context, options.allowed_hosts, address, impl->port);
  impl->Accept();
  impl->Poll();
  for (auto& loop : impl->loops)
    impl->threads.emplace_back([impl, ioc = &loop->ioc] { ioc->run(); });
  return std::unique_ptr<Server>(new Server(impl));
}

uint16_t Server::port() const { return impl_->port; }

void Server::Stop() {
  if (impl_->stopped.exchange(true)) return;
  auto impl = impl_;
  net::post(impl->loops[0]->ioc, [impl] {
    beast::error_code ec;
    impl->acceptor->close(ec);
    impl->poll_timer->cancel();
    impl->accept_retry->cancel();
    impl->state->stopping = true;
    impl->state->CloseAll();  // WebSockets get a close frame
  });
  // In-flight requests and ingests finish; after the grace period the rest is cut off.
  // The stopper is joined by Wait, so once Wait returns no thread of the server holds
  // it: its store is closed by whoever drops the Server (a test removing the store's
  // directory met its WAL file being deleted by a detached stopper). `raw` is valid
  // until then: the Server's destructor waits.
  std::lock_guard lock(impl->stopper_mu);
  impl->stopper = std::thread([raw = impl.get()] {
    // One grace period for everything: queued ingests and in-flight requests.
    const auto deadline = std::chrono::steady_clock::now() + raw->state->options.shutdown_grace;
    raw->state->writer.Drain(raw->state->options.shutdown_grace);
    while (raw->state->connections.load() > 0 && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    for (auto& loop : raw->loops) loop->ioc.stop();
  });
}

void Server::Wait() {
  for (auto& t : impl_->threads)
    if (t.joinable()) t.join();
  std::thread stopper;
  {
    std::lock_guard lock(impl_->stopper_mu);
    stopper = std::move(impl_->stopper);
  }
  if (stopper.joinable()) stopper.join();
}

Result<void> Server::Run(const ServerOptions& options,
                         const std::function<void(uint16_t)>& on_listening) {
  auto server = Start(options);
  if (!server) return server.error();
  if (on_listening) on_listening((*server)->port());
  net::io_context signals_ioc;
  net::signal_set signals(signals_ioc, SIGINT, SIGTERM);
  signals.async_wait([&](beast::error_code, int) { (*server)->Stop(); });
  std::thread waiter([&] { signals_ioc.run(); });
  (*server)->Wait();
  signals_ioc.stop();
  waiter.join();
  return {};
}

}  // namespace strata::server
