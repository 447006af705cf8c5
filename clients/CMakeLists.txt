# clients/cpp: strata::client, the C++ client library for VR integrations (and the CLI's
# `strata fetch` / `strata watch`). It uses only the public HTTP/WS API, and of ours only
# the vocabulary library (strata::core: the WS message format and subscription filter,
# the tile math). clients/web: the web app (npm, built by `make build`).
add_library(strata_client STATIC
  cpp/src/client.cpp
  cpp/src/fetch.cpp
  cpp/src/watch.cpp
  cpp/src/options_valid.cpp)
add_library(strata::client ALIAS strata_client)
target_include_directories(strata_client PUBLIC cpp/include)
target_link_libraries(strata_client
  PUBLIC strata::core nlohmann_json::nlohmann_json
  PRIVATE Boost::headers Boost::system Threads::Threads
          strata_warnings)
