# The CLI. Local mode links core; the network client library arrives with the
# service (issue 5).

# isoslice_render: PNG pictures of meshes, bands and isolines (cairo).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
add_library(isoslice_render STATIC render.cpp)
target_include_directories(isoslice_render PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(isoslice_render PUBLIC isoslice_core PkgConfig::CAIRO PRIVATE isoslice_warnings)

add_executable(isoslice cli/main.cpp)
target_link_libraries(isoslice PRIVATE isoslice_render isoslice_fields isoslice_core isoslice_warnings)
target_compile_definitions(isoslice PRIVATE ISOSLICE_VERSION="${PROJECT_VERSION}")
