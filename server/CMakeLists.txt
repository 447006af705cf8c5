# strata::server — Boost.Beast HTTP + WebSocket. Beast stays inside a few server .cpp files.
add_library(strata_server INTERFACE)
add_library(strata::server ALIAS strata_server)
target_include_directories(strata_server INTERFACE include)
target_link_libraries(strata_server INTERFACE strata::mapping strata::proto Boost::headers Boost::system
  OpenSSL::SSL Threads::Threads)
