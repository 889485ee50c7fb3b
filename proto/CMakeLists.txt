# isoslice_proto: the generated protobuf and gRPC code of isoslice.v1, the
# one library server/ and client/ link for the wire format.
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(OpenSSL REQUIRED)

set(ISOSLICE_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/isoslice/v1/isoslice.proto)
set(ISOSLICE_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(ISOSLICE_PROTO_SRCS
    ${ISOSLICE_PROTO_OUT}/isoslice/v1/isoslice.pb.cc
    ${ISOSLICE_PROTO_OUT}/isoslice/v1/isoslice.grpc.pb.cc)
set(ISOSLICE_PROTO_HDRS
    ${ISOSLICE_PROTO_OUT}/isoslice/v1/isoslice.pb.h
    ${ISOSLICE_PROTO_OUT}/isoslice/v1/isoslice.grpc.pb.h)
file(MAKE_DIRECTORY ${ISOSLICE_PROTO_OUT})
add_custom_command(
  OUTPUT ${ISOSLICE_PROTO_SRCS} ${ISOSLICE_PROTO_HDRS}
  COMMAND protobuf::protoc
  ARGS --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
       --cpp_out=${ISOSLICE_PROTO_OUT}
       --grpc_out=${ISOSLICE_PROTO_OUT}
       --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
       ${ISOSLICE_PROTO}
  DEPENDS ${ISOSLICE_PROTO}
  COMMENT "protoc: isoslice/v1/isoslice.proto"
  VERBATIM)

add_library(isoslice_proto STATIC ${ISOSLICE_PROTO_SRCS})
target_include_directories(isoslice_proto SYSTEM PUBLIC ${ISOSLICE_PROTO_OUT})
target_link_libraries(isoslice_proto PUBLIC gRPC::grpc++ protobuf::libprotobuf)

# isoslice_wire: core types <-> isoslice.v1 messages (chunking and
# reassembly with validation), shared by the server and the client library.
add_library(isoslice_wire STATIC wire.cpp)
target_include_directories(isoslice_wire PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(isoslice_wire PUBLIC isoslice_proto isoslice_base PRIVATE OpenSSL::Crypto isoslice_warnings)
