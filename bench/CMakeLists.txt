# Benchmarks: Google Benchmark micro runs; macro runs are scripts beside them.
add_executable(log_bench log_bench.cpp)
target_link_libraries(log_bench PRIVATE strata::log benchmark::benchmark strata_warnings)
add_executable(tsdf_bench tsdf_bench.cpp)
target_link_libraries(tsdf_bench PRIVATE strata::mapping strata::ingest strata::sim strata_warnings)
# Issue 6's product costs on an ingested store: products_bench STORE LOG POSES.tum.
add_executable(products_bench products_bench.cpp)
target_link_libraries(products_bench PRIVATE strata::mapping strata::ingest strata_warnings)
add_executable(store_bench store_bench.cpp)
target_link_libraries(store_bench PRIVATE strata::mapping strata_warnings)
# WebSocket push latency and memory per subscriber of a running `strata serve` (bench/push.sh).
add_executable(ws_bench ws_bench.cpp)
target_link_libraries(ws_bench PRIVATE Boost::headers Boost::system Threads::Threads
                                       nlohmann_json::nlohmann_json strata_warnings)
# The march's traversal alone (BENCHMARKS.md, TSDF integration, session 14).
add_executable(traverse_bench traverse_bench.cpp)
target_link_libraries(traverse_bench PRIVATE OpenVDB::openvdb Eigen3::Eigen strata_warnings)
set_source_files_properties(traverse_bench.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
