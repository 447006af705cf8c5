cmake_minimum_required(VERSION 3.25)
# C is needed: VTK (pulled in by PCL) wants MPI's C target.
project(strata VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

option(STRATA_WERROR "Treat warnings as errors" OFF)
option(STRATA_FUZZ "Build only the libFuzzer targets and the libraries they test (clang)" OFF)
option(STRATA_BUILD_TESTS "Build the GoogleTest suites" ON)
option(STRATA_BUILD_BENCH "Build the benchmarks" ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

# Debian 12 find modules for OpenVDB and GeographicLib.
list(APPEND CMAKE_MODULE_PATH
  ${CMAKE_SOURCE_DIR}/cmake
  /usr/lib/x86_64-linux-gnu/cmake/OpenVDB
  /usr/share/cmake/geographiclib)

# Warnings for our own targets only (strata_warnings is linked PRIVATE).
add_library(strata_warnings INTERFACE)
target_compile_options(strata_warnings INTERFACE -Wall -Wextra -Wpedantic
  # GCC 12 reports false -Warray-bounds / -Wstringop-overflow on Eigen float code.
  $<$<CXX_COMPILER_ID:GNU>:-Wno-error=array-bounds -Wno-error=stringop-overflow -Wno-error=maybe-uninitialized>)
if(STRATA_WERROR)
  target_compile_options(strata_warnings INTERFACE -Werror)
endif()

# ---------------------------------------------------------------- dependencies
# All from Debian 12 packages (scripts/setup); nothing is downloaded.
find_package(Protobuf REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(ZLIB REQUIRED)
find_package(Threads REQUIRED)

if(STRATA_FUZZ)
  # Fuzz build: only the libraries under test.
  add_subdirectory(proto)
  add_subdirectory(ingest/log)
  add_subdirectory(tests/fuzz)
  return()
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
# PCL before OpenVDB: both define TBB targets.
find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search registration)
find_package(OpenVDB REQUIRED)
find_package(TBB REQUIRED)
find_package(draco REQUIRED)
find_package(meshoptimizer REQUIRED)
find_package(GDAL REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Boost 1.74 REQUIRED COMPONENTS system)
find_package(GeographicLib REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)

add_subdirectory(core)
add_subdirectory(proto)
add_subdirectory(mapping)
add_subdirectory(ingest)
add_subdirectory(sim)
add_subdirectory(server)
add_subdirectory(clients)
add_subdirectory(apps)

if(STRATA_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
  add_subdirectory(tests)
endif()
if(STRATA_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
