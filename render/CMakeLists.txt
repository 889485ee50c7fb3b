# isoslice_render: PNG pictures of meshes, bands and isolines (cairo), to a
# file or to memory. Used by the CLI and by the server; depends on core only.
find_package(PkgConfig REQUIRED)
# GLOBAL: the load tester draws its latency plot with cairo too.
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET GLOBAL cairo)
add_library(isoslice_render STATIC render.cpp)
target_include_directories(isoslice_render PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(isoslice_render PUBLIC isoslice_core PkgConfig::CAIRO PRIVATE isoslice_warnings)
