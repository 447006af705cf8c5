# The progress line of long commands (tested alone by apps_unit_test).
add_library(strata_progress STATIC progress.cpp)
target_include_directories(strata_progress PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(strata_progress PRIVATE strata_warnings)

# strata — the one command-line front end; thin subcommands over the libraries.
add_executable(strata
  main.cpp
  cmd_log.cpp
  cmd_simulate.cpp
  cmd_store.cpp
  cmd_eval.cpp
  cmd_consistency.cpp
  cmd_eval_dem.cpp
  cmd_localize.cpp
  cmd_slam.cpp
  cmd_export.cpp
  cmd_soundings.cpp
  cmd_serve.cpp
  cmd_client.cpp)
target_link_libraries(strata PRIVATE strata_progress strata::server strata::client strata::ingest strata::log strata::mapping strata::sim
  GDAL::GDAL CLI11::CLI11 nlohmann_json::nlohmann_json Boost::headers strata_warnings)
