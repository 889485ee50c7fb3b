# isoslice-server: the isoslice.v1 gRPC service (callback API), with health
# checking, reflection, Prometheus metrics (cpp-httplib) and spdlog logs.
find_package(gRPC CONFIG REQUIRED)
find_package(spdlog REQUIRED)
find_package(absl REQUIRED)
find_package(PkgConfig REQUIRED)
# GLOBAL: tests/server_test scrapes /metrics with it too.
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)

# Everything but main(), so tests could link the pieces.
add_library(isoslice_server STATIC
  admission.cpp
  idle_watchdog.cpp
  job.cpp
  mesh_cache.cpp
  metrics.cpp
  service.cpp
  status.cpp
)
target_include_directories(isoslice_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(isoslice_server
  PUBLIC isoslice_wire isoslice_proto gRPC::grpc++
  PRIVATE isoslice_render isoslice_fields isoslice_core spdlog::spdlog PkgConfig::HTTPLIB
          isoslice_warnings)

add_executable(isoslice-server main.cpp)
target_link_libraries(isoslice-server PRIVATE
  isoslice_server gRPC::grpc++_reflection spdlog::spdlog
  absl::flags absl::flags_parse absl::flags_usage isoslice_warnings)
target_compile_definitions(isoslice-server PRIVATE ISOSLICE_VERSION="${PROJECT_VERSION}")
