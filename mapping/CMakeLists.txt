# strata::mapping — frames, TSDF, versions, products, tile math, store (DESIGN.md section 3).
# Never depends on protobuf or Beast.
add_library(strata_mapping STATIC
  src/frames.cpp
  src/site_frame.cpp
  src/tsdf_integrate.cpp
  src/tsdf_batch.cpp
  src/tsdf_volume.cpp
  src/heightmap.cpp
  src/leaf_codec.cpp
  src/signing.cpp
  src/version.cpp
  src/sqlite_store.cpp
  src/sqlite_open.cpp
  src/sqlite_scans.cpp
  src/sqlite_tiles.cpp
  src/products.cpp
  src/dem_tile_pack.cpp
  src/verify.cpp
  src/head.cpp
  src/dem_tile.cpp
  src/dem_pyramid.cpp
  src/volumes.cpp
  src/diff_products.cpp
  src/dem_export.cpp
  src/dem_evaluation.cpp
  src/sounding_projection.cpp
  src/mesh_tile.cpp
  src/options_valid.cpp
  src/glb_writer.cpp)
add_library(strata::mapping ALIAS strata_mapping)
target_include_directories(strata_mapping PUBLIC include)
target_link_libraries(strata_mapping
  PUBLIC strata::core Eigen3::Eigen OpenVDB::openvdb TBB::tbb
  PRIVATE strata_warnings ${GeographicLib_LIBRARIES}
          draco::draco meshoptimizer::meshoptimizer GDAL::GDAL
          SQLite::SQLite3 OpenSSL::Crypto ZLIB::ZLIB nlohmann_json::nlohmann_json)
target_include_directories(strata_mapping PRIVATE ${GeographicLib_INCLUDE_DIRS})
# The march's AVX2 lanes and its scalar traversals must round alike (the leaves a band
# needs are found by one, the voxels updated by the other): no fused multiply-adds, even
# where the compiler is allowed FMA (-march=native). tsdf_batch.cpp alike: it shares the
# inline code of tsdf_batch.h with tsdf_integrate.cpp.
set_source_files_properties(src/tsdf_integrate.cpp src/tsdf_batch.cpp
                            PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
