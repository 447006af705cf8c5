# strata::sim — synthetic site, vehicle, sensors, excavation; writes vehicle logs and truth.
add_library(strata_sim INTERFACE)
add_library(strata::sim ALIAS strata_sim)
target_include_directories(strata_sim INTERFACE include)
target_link_libraries(strata_sim INTERFACE strata::ingest strata::mapping)
