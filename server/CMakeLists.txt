# strata::server_core — the socket-free pieces of the server: request-target and tile
# path parsing, token auth and tickets, Prometheus metrics, WebSocket messages. No Beast
# and no OpenVDB, so the fuzz build (STRATA_FUZZ, tests/fuzz) can build it too.
if(NOT TARGET strata_core)
  add_subdirectory(${PROJECT_SOURCE_DIR}/core ${CMAKE_BINARY_DIR}/core)
endif()
if(NOT TARGET nlohmann_json::nlohmann_json)
  find_package(nlohmann_json 3.11 REQUIRED)
endif()
add_library(strata_server_core STATIC
  src/request_target.cpp
  src/auth.cpp
  src/metrics.cpp
  src/options_valid_core.cpp)
add_library(strata::server_core ALIAS strata_server_core)
target_include_directories(strata_server_core PUBLIC include)
target_link_libraries(strata_server_core
  PUBLIC strata::core
  PRIVATE OpenSSL::Crypto nlohmann_json::nlohmann_json strata_warnings)

# strata::server — the tile service, the request handler and the Boost.Beast HTTP +
# WebSocket server. Beast stays inside http_server.cpp.
if(NOT STRATA_FUZZ)
  add_library(strata_server STATIC
    src/tile_service.cpp
    src/route_table.cpp
    src/handler.cpp
    src/api_routes.cpp
    src/server_state.cpp
    src/subscribers.cpp
    src/ingest_writer.cpp
    src/http_server.cpp
    src/ws_ingest.cpp
    src/options_valid.cpp)
  add_library(strata::server ALIAS strata_server)
  target_include_directories(strata_server PUBLIC include)
  target_link_libraries(strata_server
    PUBLIC strata::server_core strata::mapping
    PRIVATE strata::ingest Boost::headers Boost::system OpenSSL::SSL Threads::Threads ZLIB::ZLIB
            nlohmann_json::nlohmann_json strata_warnings)
endif()
