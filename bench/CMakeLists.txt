# Benchmarks: Google Benchmark micro runs; macro runs are scripts beside them.
add_executable(log_bench log_bench.cpp)
target_link_libraries(log_bench PRIVATE strata::log benchmark::benchmark strata_warnings)
add_executable(tsdf_bench tsdf_bench.cpp)
target_link_libraries(tsdf_bench PRIVATE strata::mapping strata::ingest strata::sim strata_warnings)
add_executable(store_bench store_bench.cpp)
target_link_libraries(store_bench PRIVATE strata::mapping strata_warnings)
