# strata::core — the vocabulary every room shares, and nothing else: Result and Error, the
# tile grids (WebMercatorQuad; the WGS84 geographic grid of Cesium terrain), the JSON
# messages of WS /ws. It depends on no other library of ours, so the C++ client and the
# fuzz build link it alone. No OpenVDB, Eigen, Beast or protobuf here.
if(NOT TARGET nlohmann_json::nlohmann_json)
  find_package(nlohmann_json 3.11 REQUIRED)
endif()
add_library(strata_core STATIC
  src/geographic_grid.cpp
  src/tiles.cpp
  src/ws_messages.cpp)
add_library(strata::core ALIAS strata_core)
target_include_directories(strata_core PUBLIC include)
target_compile_features(strata_core PUBLIC cxx_std_20)
target_link_libraries(strata_core PRIVATE nlohmann_json::nlohmann_json strata_warnings)
