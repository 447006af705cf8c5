include(GoogleTest)

# One test binary per module (STYLE.md section 8).
# Sanitized builds (preset asan) run the simulated surveys several times slower.
set(STRATA_TEST_TIMEOUT 300)
if(CMAKE_CXX_FLAGS MATCHES "sanitize=[^ ]*address")
  set(STRATA_TEST_TIMEOUT 1200)
endif()

function(strata_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main strata_warnings)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${STRATA_TEST_TIMEOUT})
endfunction()

strata_test(ingest_test SOURCES ingest/crc32c_test.cpp ingest/log_test.cpp LIBS strata::log OpenSSL::Crypto)
strata_test(ingest_sim_test SOURCES ingest/scan_prep_test.cpp ingest/consistency_test.cpp
  ingest/registration_test.cpp ingest/slam_test.cpp ingest/map_registration_test.cpp
  ingest/ingest_resume_test.cpp
  LIBS strata::ingest strata::sim)
strata_test(mapping_test SOURCES mapping/frames_test.cpp mapping/tsdf_test.cpp mapping/store_test.cpp
  mapping/head_test.cpp
  mapping/products_store_test.cpp LIBS strata::mapping SQLite::SQLite3)
strata_test(deps_test SOURCES deps/deps_test.cpp deps/deps_pcl_test.cpp
  LIBS Eigen3::Eigen OpenVDB::openvdb TBB::tbb draco::draco meshoptimizer::meshoptimizer
       GDAL::GDAL SQLite::SQLite3 OpenSSL::Crypto ZLIB::ZLIB Boost::headers Threads::Threads
       ${GeographicLib_LIBRARIES} ${PCL_LIBRARIES} nlohmann_json::nlohmann_json)
target_include_directories(deps_test PRIVATE ${PCL_INCLUDE_DIRS} ${GeographicLib_INCLUDE_DIRS})

strata_test(apps_unit_test SOURCES apps/progress_test.cpp LIBS strata_progress)
strata_test(apps_test SOURCES apps/cli_test.cpp apps/ingest_cli_test.cpp
  apps/soundings_cli_test.cpp
  LIBS strata::log strata::mapping GDAL::GDAL nlohmann_json::nlohmann_json)
target_compile_definitions(apps_test PRIVATE STRATA_BIN="$<TARGET_FILE:strata>"
  STRATA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(apps_test strata)

# Reliability (issue 10): crash recovery, a full disk and a read-only store, bad ingest inputs.
strata_test(reliability_test SOURCES apps/crash_recovery_test.cpp apps/store_faults_test.cpp
  apps/ingest_bad_input_test.cpp apps/ingest_identity_test.cpp apps/ingest_resume_cli_test.cpp apps/ingest_resume_bad_input_test.cpp
  LIBS strata::ingest strata::log strata::mapping GDAL::GDAL nlohmann_json::nlohmann_json)
target_compile_definitions(reliability_test PRIVATE STRATA_BIN="$<TARGET_FILE:strata>"
  STRATA_TEST_CACHE_DIR="${CMAKE_CURRENT_BINARY_DIR}/reliability-cache")
add_dependencies(reliability_test strata)

strata_test(sim_test SOURCES sim/sim_physics_test.cpp sim/sim_log_test.cpp
  sim/options_valid_test.cpp
  LIBS strata::sim strata::ingest GDAL::GDAL nlohmann_json::nlohmann_json)
target_compile_definitions(sim_test PRIVATE STRATA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
strata_test(mapping_sim_test SOURCES mapping/tsdf_sim_test.cpp
  LIBS strata::mapping strata::ingest strata::sim)
strata_test(eval_test SOURCES ingest/evaluation_test.cpp ingest/calibration_test.cpp
  ingest/options_valid_test.cpp
  LIBS strata::ingest nlohmann_json::nlohmann_json)
target_compile_definitions(eval_test PRIVATE STRATA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
strata_test(localizer_test SOURCES ingest/localizer_test.cpp ingest/localizer_mission_test.cpp
  LIBS strata::ingest strata::sim)
# The vocabulary library alone: it links nothing else of ours.
strata_test(core_test SOURCES core/tiles_test.cpp core/geographic_grid_test.cpp core/ws_messages_test.cpp
  LIBS strata::core nlohmann_json::nlohmann_json)
strata_test(products_test SOURCES mapping/dem_tile_test.cpp
  mapping/dem_pyramid_test.cpp mapping/volumes_test.cpp mapping/options_valid_test.cpp
  LIBS strata::mapping GDAL::GDAL)
strata_test(products_sim_test SOURCES mapping/volumes_sim_test.cpp
  LIBS strata::mapping strata::ingest strata::sim GDAL::GDAL)
strata_test(server_core_test SOURCES server/request_target_test.cpp server/auth_test.cpp
  server/metrics_test.cpp
  LIBS strata::server_core nlohmann_json::nlohmann_json)
strata_test(mesh_test SOURCES mapping/mesh_tile_test.cpp
  LIBS strata::mapping draco::draco nlohmann_json::nlohmann_json)
strata_test(server_test SOURCES server/handler_test.cpp server/route_table_test.cpp
  server/lru_cache_test.cpp server/single_flight_test.cpp server/options_valid_test.cpp
  LIBS strata::server strata::mapping ZLIB::ZLIB nlohmann_json::nlohmann_json)
target_include_directories(server_test PRIVATE ${PROJECT_SOURCE_DIR}/server/src)
strata_test(client_test SOURCES clients/client_live_test.cpp clients/options_valid_test.cpp
  LIBS strata::client strata::server strata::mapping strata::ingest strata::sim Boost::headers
       Boost::system Threads::Threads nlohmann_json::nlohmann_json)
target_compile_definitions(client_test PRIVATE STRATA_BIN="$<TARGET_FILE:strata>")
add_dependencies(client_test strata)

strata_test(server_live_test SOURCES server/server_live_test.cpp server/server_live_ws_test.cpp
  server/server_bad_input_test.cpp server/server_bad_input_ws_test.cpp server/server_tls_test.cpp
  server/server_hardening_test.cpp
  LIBS strata::server strata::mapping strata::ingest strata::sim Boost::headers Boost::system
       OpenSSL::SSL Threads::Threads nlohmann_json::nlohmann_json)
# The lanes' test compares AVX2 and scalar traversals bit for bit (see mapping/CMakeLists.txt).
set_source_files_properties(mapping/tsdf_test.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
