// Internal: one WebSocket subscriber of /ws (the Beast part of the push; included only
// by http_server.cpp). Reads subscribe/ping messages and writes versions, resyncs and
// poses from a bounded queue filled only on its strand (Beast's chat-multi websocket
// session).
#pragma once

#include <boost/asio/post.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <deque>
#include <memory>
#include <string>

#include "server_state.h"
#include "ws_accept.h"

namespace strata::server::ws_session {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

/// One WebSocket subscriber of /ws: reads subscribe/ping messages, writes from a bounded
/// queue filled only on its strand. `Next`: beast::tcp_stream, or an ssl_stream over one.
template <class Next>
class WsSession : public Subscriber, public std::enable_shared_from_this<WsSession<Next>> {
 public:
  WsSession(Next&& next, std::shared_ptr<SharedState> state)
      : ws_(std::move(next)), state_(std::move(state)) {
    ++state_->connections;  // a WebSocket counts against max_connections too
  }
  ~WsSession() override { --state_->connections; }

  template <class Body>
  void Run(http::request<Body> req, bool offered_protocol) {
    ConfigureServerWs(ws_, state_->options.max_ws_message_bytes, offered_protocol);
    ws_.async_accept(req,
                     beast::bind_front_handler(&WsSession::OnAccept, this->shared_from_this()));
  }

  /// From any thread: queues `msg` on the strand.
  void SendText(std::shared_ptr<const std::string> msg) override {
    net::post(ws_.get_executor(), [self = this->shared_from_this(), msg] { self->Enqueue(msg); });
  }
  void SendVersion(std::shared_ptr<const VersionPush> version) override {
    net::post(ws_.get_executor(), [self = this->shared_from_this(), version = std::move(version)] {
      self->Enqueue(version->MessageFor(self->subscription_));
      self->last_version_ = version->id();
    });
  }
  void Close() override {
    net::post(ws_.get_executor(), [self = this->shared_from_this()] {
      if (!self->ws_.is_open()) return;
      self->closing_ = true;
      self->ws_.async_close(websocket::close_code::going_away, [self](beast::error_code) {});
    });
  }

 private:
  void OnAccept(beast::error_code ec) {
    if (ec) return;
    state_->subscribers.Join(this->weak_from_this());
    joined_ = true;
    DoRead();
  }
  void DoRead() {
    ws_.async_read(buffer_,
                   beast::bind_front_handler(&WsSession::OnRead, this->shared_from_this()));
  }
  void OnRead(beast::error_code ec, size_t) {
    if (ec) {
      Leave();
      return;
    }
    const std::string text = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    static constexpr std::array<std::string_view, 2> kLayers = {"dem", "mesh"};
    auto m = ParseClientMessage(text, kLayers);
    if (!m) {
      Enqueue(std::make_shared<const std::string>(ErrorMessage(m.error().message)));
    } else if (m->type == ClientMessageType::kPing) {
      Enqueue(std::make_shared<const std::string>(PongMessage()));
    } else {
      subscription_ = m->subscription;
    }
    DoRead();
  }
  void Enqueue(std::shared_ptr<const std::string> msg) {
    if (closing_) return;
    if (queue_.size() >= state_->options.ws_queue_messages) {
      // A client whose one write has not gone out for ws_stall_timeout is not reading at
      // all: it is dropped, and its socket's memory (kernel and queue) with it. It can
      // reconnect and catch up from the versions API.
      if (writing_ &&
          std::chrono::steady_clock::now() - write_started_ > state_->options.ws_stall_timeout) {
        closing_ = true;
        state_->metrics.IncWsMessages("dropped");
        Leave();
        beast::error_code ignored;
        beast::get_lowest_layer(ws_).socket().close(ignored);
        return;
      }
      // A slow client: what it missed collapses to one resync.
      const bool writing = writing_;
      std::shared_ptr<const std::string> head = writing ? queue_.front() : nullptr;
      queue_.clear();
      if (head) queue_.push_back(head);
      queue_.push_back(std::make_shared<const std::string>(
          ResyncMessage(std::max(last_version_, state_->service->latest()))));
      state_->metrics.IncWsMessages("resync");
      return;
    }
    queue_.push_back(std::move(msg));
    if (!writing_) DoWrite();
  }
  void DoWrite() {
    writing_ = true;
    write_started_ = std::chrono::steady_clock::now();
    ws_.text(true);
    ws_.async_write(net::buffer(*queue_.front()),
                    beast::bind_front_handler(&WsSession::OnWrite, this->shared_from_this()));
  }
  void OnWrite(beast::error_code ec, size_t) {
    writing_ = false;
    if (ec) {
      Leave();
      return;
    }
    queue_.pop_front();
    if (!queue_.empty()) DoWrite();
  }
  void Leave() {
    if (joined_) state_->subscribers.Leave(this);
    joined_ = false;
  }

  websocket::stream<Next> ws_;
  std::shared_ptr<SharedState> state_;
  beast::flat_buffer buffer_;
  std::deque<std::shared_ptr<const std::string>> queue_;
  Subscription subscription_;
  int64_t last_version_ = 0;
  bool writing_ = false, closing_ = false, joined_ = false;
  std::chrono::steady_clock::time_point write_started_;
};

}  // namespace strata::server::ws_session
