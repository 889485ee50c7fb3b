# The client library and the CLI. Local mode links core; network mode
# (--server) links the client library; pictures come from render/.

# isoslice_client: the thin C++ client of the isoslice.v1 service (domain
# types in, absl::StatusOr out). No CGAL: it links the wire helpers only.
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
add_library(isoslice_client STATIC client.cpp)
target_include_directories(isoslice_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(isoslice_client
  PUBLIC isoslice_base absl::status absl::statusor
  PRIVATE isoslice_wire isoslice_proto gRPC::grpc++ isoslice_warnings)

# Another service using the client: a few lines.
add_executable(isoslice-client-example examples/extract_example.cpp)
target_link_libraries(isoslice-client-example PRIVATE isoslice_client isoslice_warnings)

add_executable(isoslice cli/main.cpp)
target_link_libraries(isoslice PRIVATE isoslice_client isoslice_render isoslice_fields isoslice_core
                      isoslice_warnings)
target_compile_definitions(isoslice PRIVATE ISOSLICE_VERSION="${PROJECT_VERSION}")

# isoslice-load, the load tester.
add_subdirectory(load)
