# strata::proto — generated C++ for the vehicle log records (proto/strata/*.proto).
add_library(strata_proto STATIC strata/log.proto)
add_library(strata::proto ALIAS strata_proto)
protobuf_generate(TARGET strata_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(strata_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(strata_proto PUBLIC protobuf::libprotobuf)
