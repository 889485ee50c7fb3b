# The CLI. Local mode links core; the network client library arrives with the
# service (issue 5).
add_executable(isoslice cli/main.cpp)
target_link_libraries(isoslice PRIVATE isoslice_fields isoslice_core isoslice_warnings)
target_compile_definitions(isoslice PRIVATE ISOSLICE_VERSION="${PROJECT_VERSION}")
