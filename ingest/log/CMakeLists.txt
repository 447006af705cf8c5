# strata::log — the vehicle log format: framing, CRC-32C, streaming reader and writer.
# Kept apart from the rest of ingest so that fuzz and sanitizer builds need only protobuf.
if(NOT TARGET strata_core)
  add_subdirectory(${PROJECT_SOURCE_DIR}/core ${CMAKE_BINARY_DIR}/core)
endif()
add_library(strata_log STATIC
  src/crc32c.cpp
  src/log_format.cpp
  src/log_reader.cpp
  src/log_writer.cpp
  src/log_summary.cpp
  src/log_sample.cpp
  src/options_valid.cpp)
add_library(strata::log ALIAS strata_log)
target_include_directories(strata_log PUBLIC include)
target_link_libraries(strata_log PUBLIC strata::core strata::proto PRIVATE OpenSSL::Crypto strata_warnings)
