# strata::sim — synthetic site, vehicle, sensors, excavation; writes vehicle logs and truth.
add_library(strata_sim STATIC
  src/config.cpp
  src/multibeam.cpp
  src/options_valid.cpp
  src/sensors.cpp
  src/simulator.cpp
  src/site_json.cpp
  src/survey.cpp
  src/terrain.cpp
  src/trajectory.cpp
  src/truth_io.cpp
  src/vehicle.cpp)
add_library(strata::sim ALIAS strata_sim)
target_include_directories(strata_sim PUBLIC include PRIVATE ${GeographicLib_INCLUDE_DIRS})
target_link_libraries(strata_sim
  PUBLIC strata::ingest strata::log strata::mapping Eigen3::Eigen
  PRIVATE strata_warnings GDAL::GDAL TBB::tbb nlohmann_json::nlohmann_json ${GeographicLib_LIBRARIES})
