# strata::base — header-only vocabulary types shared by every library (Result, Error).
add_library(strata_base INTERFACE)
add_library(strata::base ALIAS strata_base)
target_include_directories(strata_base INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(strata_base INTERFACE cxx_std_20)
