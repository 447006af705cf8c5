# libFuzzer targets (clang, preset "fuzz"): only the libraries under test are built.
add_executable(fuzz_log_reader log_reader_fuzz.cpp)
target_link_libraries(fuzz_log_reader PRIVATE strata::log)
target_link_options(fuzz_log_reader PRIVATE -fsanitize=fuzzer)
