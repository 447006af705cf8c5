# strata::ingest — log format (strata::log, in log/), acoustics, decoding, calibration,
# localization, scan preparation, registration, SLAM, evaluation. PCL stays inside
# ingest .cpp files.
add_subdirectory(log)
# The rooms of ingest/src (the public headers stay in include/strata/ingest/):
#   (top)         the pipeline: IngestLog's stages and its ingest pass, option checks
#   scans/        records to map-frame points: the scan loop, preparation, sound speed
#   navigation/   the pose source: the ESKF localizer by its steps, the RTS smoother,
#                 trajectories
#   registration/ scan-to-map registration, point-to-plane ICP, drift-correcting SLAM
#   evaluation/   accuracy: APE/RPE as evo, cross-pass consistency, hand-eye calibration
add_library(strata_ingest STATIC
  src/ingest_log.cpp
  src/ingest_log_parts.cpp
  src/ingest_pass.cpp
  src/options_valid.cpp
  src/scans/scan_loop.cpp
  src/scans/scan_prep.cpp
  src/scans/sound_speed.cpp
  src/navigation/localizer.cpp
  src/navigation/localizer_filter.cpp
  src/navigation/localizer_output.cpp
  src/navigation/localizer_updates.cpp
  src/navigation/pose_trajectory.cpp
  src/registration/map_registration.cpp
  src/registration/registration.cpp
  src/registration/slam.cpp
  src/registration/slam_io.cpp
  src/registration/slam_solve.cpp
  src/evaluation/calibration.cpp
  src/evaluation/consistency.cpp
  src/evaluation/evaluation.cpp)
add_library(strata::ingest ALIAS strata_ingest)
target_include_directories(strata_ingest PUBLIC include PRIVATE src)  # src: rotation.h
target_link_libraries(strata_ingest PUBLIC strata::log strata::mapping Eigen3::Eigen
  PRIVATE strata_warnings nlohmann_json::nlohmann_json Boost::headers ${GeographicLib_LIBRARIES})
target_include_directories(strata_ingest PRIVATE ${GeographicLib_INCLUDE_DIRS} ${PCL_INCLUDE_DIRS})
target_link_libraries(strata_ingest PRIVATE pcl_kdtree pcl_common)
