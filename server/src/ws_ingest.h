/// @file ws_ingest.h
/// @brief Internal: `WS /ingest`, a vehicle's live record stream (DESIGN.md section 4):
/// one binary message per frame, the LogHeader first, then LogRecords.
///
/// Every valid frame is appended to a staged log file as it arrives (a bad frame is
/// refused with an error message and skipped; what came before it is kept), pose records
/// are pushed to /ws subscribers at once as `pose` messages, and when the client sends
/// the text message {"type":"end"} (or closes) the staged log goes through the same
/// pipeline as `strata ingest`, on the one writer thread; after "end" the answer is
/// {"type":"ingested","versions":[...]} (or {"type":"error",...}) before the close.
#pragma once

#include <boost/beast/core/tcp_stream.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl/ssl_stream.hpp>
#include <memory>
#include <string>

#include "server_state.h"

namespace strata::server {

/// Over plain TCP, and over TLS.
/// `log_name`: the log's name for its versions' provenance (`?name=`, UploadName).
void StartWsIngest(boost::beast::tcp_stream&& stream,
                   boost::beast::http::request<boost::beast::http::empty_body> request,
                   std::shared_ptr<SharedState> state, bool offered_protocol, std::string log_name);
void StartWsIngest(boost::beast::ssl_stream<boost::beast::tcp_stream>&& stream,
                   boost::beast::http::request<boost::beast::http::empty_body> request,
                   std::shared_ptr<SharedState> state, bool offered_protocol, std::string log_name);

}  // namespace strata::server
