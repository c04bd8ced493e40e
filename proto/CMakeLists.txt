# braccio_proto: the gateway's API (braccio/v1), generated C++ for the server, the client
# library and the tests.
find_package(Protobuf REQUIRED)

set(BRACCIO_PROTO_FILES ${CMAKE_CURRENT_SOURCE_DIR}/braccio/v1/api.proto)
set(BRACCIO_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${BRACCIO_PROTO_OUT})

set(generated)
foreach(proto ${BRACCIO_PROTO_FILES})
  file(RELATIVE_PATH rel ${CMAKE_CURRENT_SOURCE_DIR} ${proto})
  string(REGEX REPLACE "\\.proto$" "" stem ${rel})
  list(APPEND generated ${BRACCIO_PROTO_OUT}/${stem}.pb.cc ${BRACCIO_PROTO_OUT}/${stem}.pb.h)
  add_custom_command(
    OUTPUT ${BRACCIO_PROTO_OUT}/${stem}.pb.cc ${BRACCIO_PROTO_OUT}/${stem}.pb.h
    COMMAND protobuf::protoc --cpp_out=${BRACCIO_PROTO_OUT} -I ${CMAKE_CURRENT_SOURCE_DIR} ${proto}
    DEPENDS ${proto} protobuf::protoc
    COMMENT "protoc ${rel}"
    VERBATIM)
endforeach()

add_library(braccio_proto ${generated})
add_library(braccio::proto ALIAS braccio_proto)
# Generated code is not held to the project's warning set; SYSTEM keeps its headers quiet in
# every target that includes them.
target_include_directories(braccio_proto SYSTEM PUBLIC ${BRACCIO_PROTO_OUT})
target_link_libraries(braccio_proto PUBLIC protobuf::libprotobuf)
