# strata::ingest — log format (strata::log, in log/), acoustics, decoding, calibration,
# localization, scan preparation, registration, SLAM, evaluation. PCL stays inside
# ingest .cpp files.
add_subdirectory(log)
add_library(strata_ingest STATIC
  src/calibration.cpp
  src/consistency.cpp
  src/evaluation.cpp
  src/ingest_log.cpp
  src/ingest_log_parts.cpp
  src/ingest_pass.cpp
  src/localizer.cpp
  src/localizer_filter.cpp
  src/localizer_output.cpp
  src/localizer_updates.cpp
  src/pose_trajectory.cpp
  src/registration.cpp
  src/scan_loop.cpp
  src/scan_prep.cpp
  src/map_registration.cpp
  src/options_valid.cpp
  src/slam.cpp
  src/slam_io.cpp
  src/slam_solve.cpp
  src/sound_speed.cpp)
add_library(strata::ingest ALIAS strata_ingest)
target_include_directories(strata_ingest PUBLIC include)
target_link_libraries(strata_ingest PUBLIC strata::log strata::mapping Eigen3::Eigen
  PRIVATE strata_warnings nlohmann_json::nlohmann_json Boost::headers ${GeographicLib_LIBRARIES})
target_include_directories(strata_ingest PRIVATE ${GeographicLib_INCLUDE_DIRS} ${PCL_INCLUDE_DIRS})
target_link_libraries(strata_ingest PRIVATE pcl_kdtree pcl_common)
