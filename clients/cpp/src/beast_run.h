// Internal: blocking calls built on Beast's asynchronous operations, so that the
// timeouts of beast::tcp_stream (expires_after) and of websocket::stream apply.
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/beast/core/error.hpp>

namespace strata::client::detail {

/// Starts an asynchronous operation with `start(handler)` and runs `ioc` until its handler
/// has run; returns the operation's error. Other handlers due meanwhile run too (a
/// cancellation posted from another thread, the WebSocket's keep-alive ping timer, which
/// stays armed between operations, so running until `ioc` is out of work would not do).
template <class Start>
boost::beast::error_code Run(boost::asio::io_context& ioc, Start&& start) {
  boost::beast::error_code result = boost::asio::error::would_block;
  bool done = false;
  start([&result, &done](boost::beast::error_code ec, auto&&...) {
    result = ec;
    done = true;
  });
  ioc.restart();
  while (!done)
    if (ioc.run_one() == 0) break;  // out of work without the handler: cannot happen
  return done ? result : boost::asio::error::make_error_code(boost::asio::error::operation_aborted);
}

}  // namespace strata::client::detail
