// Internal: the options every server-side WebSocket gets before its accept (WS /ws and
// WS /ingest): Beast's suggested server timeouts (with keep-alive pings), the largest
// message it reads, and the handshake answer's Server header and subprotocol echo.
#pragma once

#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <cstddef>

#include "strata/server/auth.h"

namespace strata::server {

/// `offered_protocol`: the client offered kWsSubprotocol, which is then echoed (never a
/// bearer item: that would hand the token back in a header).
template <class WebSocket>
void ConfigureServerWs(WebSocket& ws, std::size_t max_message_bytes, bool offered_protocol) {
  namespace beast = boost::beast;
  namespace websocket = beast::websocket;
  ws.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
  ws.read_message_max(max_message_bytes);
  ws.set_option(
      websocket::stream_base::decorator([offered_protocol](websocket::response_type& res) {
        res.set(beast::http::field::server, "strata");
        if (offered_protocol)
          res.set(beast::http::field::sec_websocket_protocol, std::string(kWsSubprotocol));
      }));
}

}  // namespace strata::server
