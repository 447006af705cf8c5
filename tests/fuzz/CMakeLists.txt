# libFuzzer targets (clang, preset "fuzz"): only the libraries under test are built.
add_executable(fuzz_log_reader log_reader_fuzz.cpp)
target_link_libraries(fuzz_log_reader PRIVATE strata::log)
target_link_options(fuzz_log_reader PRIVATE -fsanitize=fuzzer)

# The server's socket-free parsers (strata::server_core: no Beast, no OpenVDB).
find_package(nlohmann_json 3.11 REQUIRED)
if(NOT TARGET strata_server_core)
  add_subdirectory(${PROJECT_SOURCE_DIR}/server ${CMAKE_BINARY_DIR}/server)
endif()
add_executable(fuzz_request_target request_target_fuzz.cpp)
target_link_libraries(fuzz_request_target PRIVATE strata::server_core)
target_link_options(fuzz_request_target PRIVATE -fsanitize=fuzzer)
add_executable(fuzz_subscribe subscribe_fuzz.cpp)
target_link_libraries(fuzz_subscribe PRIVATE strata::core)
target_link_options(fuzz_subscribe PRIVATE -fsanitize=fuzzer)
add_executable(fuzz_tile_coords tile_coords_fuzz.cpp)
target_link_libraries(fuzz_tile_coords PRIVATE strata::server_core)
target_link_options(fuzz_tile_coords PRIVATE -fsanitize=fuzzer)

# The store's DEM row decoder: its one source file (zlib only) and the tile math.
add_executable(fuzz_dem_row dem_row_fuzz.cpp ${PROJECT_SOURCE_DIR}/mapping/src/dem_tile_pack.cpp)
target_include_directories(fuzz_dem_row PRIVATE ${PROJECT_SOURCE_DIR}/mapping/include)
target_link_libraries(fuzz_dem_row PRIVATE strata::core ZLIB::ZLIB)
target_link_options(fuzz_dem_row PRIVATE -fsanitize=fuzzer)
