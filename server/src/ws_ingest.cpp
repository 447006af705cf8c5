#include "ws_ingest.h"

#include <boost/asio/post.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "strata/ingest/log_format.h"
#include "strata/mapping/site_frame.h"
#include "ws_accept.h"

namespace strata::server {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;

/// `Next`: beast::tcp_stream, or an ssl_stream over one.
template <class Next>
class WsIngestSession : public std::enable_shared_from_this<WsIngestSession<Next>> {
 public:
  WsIngestSession(Next&& next, std::shared_ptr<SharedState> state, std::string log_name)
      : ws_(std::move(next)),
        state_(std::move(state)),
        log_name_(std::move(log_name)),
        frame_({state_->service->site().origin_lat_deg, state_->service->site().origin_lon_deg,
                state_->service->site().origin_h_m}) {
    ++state_->connections;
  }
  ~WsIngestSession() { --state_->connections; }

  void Run(http::request<http::empty_body> req, bool offered_protocol) {
    ConfigureServerWs(ws_, state_->options.max_ws_ingest_frame_bytes, offered_protocol);
    ws_.async_accept(req, [self = this->shared_from_this()](beast::error_code ec) {
      if (!ec) self->DoRead();
    });
  }

 private:
  void DoRead() {
    ws_.async_read_some(
        buffer_, kReadChunk,
        [self = this->shared_from_this()](beast::error_code ec, size_t) { self->OnSome(ec); });
  }

  /// A part of a message. The only text message is {"type":"end"}: one past the limit is
  /// refused at once, unparsed, and the rest of it passed over as it arrives, never
  /// buffered whole (the probe's 63 MiB of '[' took 5 GB and 14 s of an I/O thread to
  /// parse). Any other message is read whole (up to the frame limit), then OnMessage.
  void OnSome(beast::error_code ec) {
    if (ec || dropped_) return Finish(false);  // closed or failed: ingest what arrived
    if (ws_.got_text() && (skipping_text_ || buffer_.size() > kMaxTextBytes)) {
      buffer_.consume(buffer_.size());
      if (!skipping_text_)
        Reply(ErrorMessage("text messages on /ingest: only {\"type\":\"end\"}, at most " +
                           std::to_string(kMaxTextBytes) + " bytes"));
      skipping_text_ = !ws_.is_message_done();
      return DoRead();
    }
    if (!ws_.is_message_done()) return DoRead();
    OnMessage();
  }

  void OnMessage() {
    const bool text = ws_.got_text();
    const std::string msg = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    if (text) {
      const auto j = nlohmann::json::parse(msg, nullptr, false);
      if (j.is_object() && j.value("type", "") == "end") return Finish(true);
      Reply(ErrorMessage("text messages on /ingest: only {\"type\":\"end\"}"));
      return DoRead();
    }
    const auto* data = reinterpret_cast<const uint8_t*>(msg.data());
    if (!out_.is_open()) {  // the header first
      proto::LogHeader header;
      if (auto r = ingest::DecodeFrame(data, msg.size(), header, 0); !r) {
        Reply(ErrorMessage("first frame is not a log header: " + r.error().message));
        return DoRead();
      }
      vehicle_ = header.vehicle_id();
      std::error_code fec;
      const auto dir = std::filesystem::path(state_->options.store_dir) / "incoming";
      std::filesystem::create_directories(dir, fec);
      path_ = (dir / ("ws-" + std::to_string(++state_->uploads) + "-" + std::to_string(::getpid()) +
                      ".slog"))
                  .string();
      out_.open(path_, std::ios::binary | std::ios::trunc);
      uint8_t version[4];
      ingest::StoreLe32(ingest::kLogFormatVersion, version);
      out_.write(ingest::kLogMagic.data(), ingest::kLogMagic.size());
      out_.write(reinterpret_cast<const char*>(version), 4);
      out_.write(msg.data(), static_cast<std::streamsize>(msg.size()));
      return DoRead();
    }
    proto::LogRecord record;
    if (auto r = ingest::DecodeFrame(data, msg.size(), record, 0); !r) {
      ++refused_;
      Reply(ErrorMessage("record " + std::to_string(records_ + refused_) +
                         " refused: " + r.error().message));
      return DoRead();
    }
    out_.write(msg.data(), static_cast<std::streamsize>(msg.size()));
    ++records_;
    if (record.has_pose()) Pose(record);
    DoRead();
  }

  /// A pose record to every /ws subscriber, at once.
  void Pose(const proto::LogRecord& r) {
    PoseUpdate p;
    p.vehicle = vehicle_;
    p.t_s = r.t();
    const auto& pm = r.pose().p_map_m();
    const auto& q = r.pose().q_map_body();
    p.enu_m = {pm.x(), pm.y(), pm.z()};
    p.q_xyzw = {q.x(), q.y(), q.z(), q.w()};
    const mapping::Geodetic g = frame_.ToGeodetic({pm.x(), pm.y(), pm.z()});
    p.lon_deg = g.lon_deg, p.lat_deg = g.lat_deg, p.h_m = g.height_m;
    state_->subscribers.Broadcast(std::make_shared<const std::string>(PoseMessage(p)));
    state_->metrics.IncWsMessages("pose");
  }

  /// Queues a text reply. A client that does not read its replies is closed once
  /// kMaxQueuedReplies wait (the probe's 5.7 M bad frames from a client that never read
  /// queued 1.5 GB of errors); what it sent that was valid is ingested as at any close.
  void Reply(std::string text) {
    if (dropped_) return;
    if (replies_.size() >= kMaxQueuedReplies) {
      dropped_ = true;
      beast::error_code ignored;
      beast::get_lowest_layer(ws_).socket().close(ignored);  // the pending read ends: Finish
      return;
    }
    replies_.push_back(std::move(text));
    if (replies_.size() == 1) WriteNext();
  }
  void WriteNext() {
    ws_.text(true);
    ws_.async_write(net::buffer(replies_.front()),
                    [self = this->shared_from_this()](beast::error_code ec, size_t) {
                      self->replies_.pop_front();
                      if (!ec && !self->replies_.empty()) self->WriteNext();
                      if (!ec && self->replies_.empty() && self->closing_) self->Close();
                    });
  }
  void Close() {
    ws_.async_close(websocket::close_code::normal,
                    [self = this->shared_from_this()](beast::error_code) {});
  }

  /// The staged log into the pipeline; with `answer`, the result goes back before the close.
  void Finish(bool answer) {
    if (finished_) return;
    finished_ = true;
    if (!out_.is_open()) {
      if (answer) {
        closing_ = true;
        Reply(ErrorMessage("no log header was sent"));
      }
      return;
    }
    out_.close();
    state_->writer.Submit(
        path_, log_name_, [self = this->shared_from_this(), answer](HttpResponse r) {
          if (!answer) return;
          net::post(self->ws_.get_executor(), [self, r = std::move(r)] {
            nlohmann::json j = nlohmann::json::parse(r.body ? *r.body : "{}", nullptr, false);
            if (r.status < 300 && j.is_object()) {
              j["type"] = "ingested";
              j["records"] = self->records_;
              j["refused"] = self->refused_;
            } else {
              j = {{"type", "error"}, {"status", r.status}, {"detail", j}};
            }
            self->closing_ = true;
            self->Reply(j.dump());
          });
        });
  }

  websocket::stream<Next> ws_;
  std::shared_ptr<SharedState> state_;
  std::string log_name_;
  mapping::SiteFrame frame_;
  beast::flat_buffer buffer_;
  std::ofstream out_;
  std::string path_, vehicle_;
  std::deque<std::string> replies_;
  uint64_t records_ = 0, refused_ = 0;
  bool finished_ = false, closing_ = false, dropped_ = false;
  bool skipping_text_ = false;  ///< passing over the rest of a refused text message
  static constexpr size_t kMaxTextBytes = 256;
  static constexpr size_t kReadChunk = 64 << 10;  ///< bytes a read takes at most
  static constexpr size_t kMaxQueuedReplies = 64;
};

}  // namespace

void StartWsIngest(beast::tcp_stream&& stream, http::request<http::empty_body> request,
                   std::shared_ptr<SharedState> state, bool offered_protocol,
                   std::string log_name) {
  std::make_shared<WsIngestSession<beast::tcp_stream>>(std::move(stream), std::move(state),
                                                       std::move(log_name))
      ->Run(std::move(request), offered_protocol);
}

void StartWsIngest(beast::ssl_stream<beast::tcp_stream>&& stream,
                   http::request<http::empty_body> request, std::shared_ptr<SharedState> state,
                   bool offered_protocol, std::string log_name) {
  std::make_shared<WsIngestSession<beast::ssl_stream<beast::tcp_stream>>>(
      std::move(stream), std::move(state), std::move(log_name))
      ->Run(std::move(request), offered_protocol);
}

}  // namespace strata::server
