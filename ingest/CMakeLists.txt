# strata::ingest — log format (strata::log, in log/), decoding, calibration, localization,
# scan preparation, registration, SLAM, evaluation. PCL stays inside ingest .cpp files.
add_subdirectory(log)
add_library(strata_ingest INTERFACE)
add_library(strata::ingest ALIAS strata_ingest)
target_include_directories(strata_ingest INTERFACE include)
target_link_libraries(strata_ingest INTERFACE strata::log strata::mapping Eigen3::Eigen)
