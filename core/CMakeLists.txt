# isoslice_base: meshes, I/O (also the polyline and stats writers), parallel_for,
# closed-form fields, the grid field (the wire helpers validate grids) and the
# shard merge. No CGAL, so it compiles fast and the light tests and the client
# library link only this; the client writes a sharded job's merged stats.
add_library(isoslice_base STATIC
  mesh.cpp
  allocator.cpp
  parallel.cpp
  mesh_io.cpp
  mesh_io/obj.cpp
  mesh_io/off.cpp
  mesh_io/ply.cpp
  mesh_io/stl.cpp
  shapes.cpp
  fields/expression.cpp
  fields/builtins.cpp
  fields/grid.cpp
  shards.cpp
  polyline_io.cpp
)
target_include_directories(isoslice_base PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(isoslice_base PUBLIC Threads::Threads PRIVATE isoslice_warnings)
# Mesh files are read by our own readers (core/mesh_io.cpp): OpenMesh's
# importers read coordinates as float and drop some faces, and every face and
# bit must survive for us.

# isoslice_core: the isoline algorithms. CGAL stays inside these .cpp files.
find_package(CGAL REQUIRED)
add_library(isoslice_core STATIC
  edge_table.cpp
  isolines.cpp
  isolines/sampling.cpp
  isolines/plm_face.cpp
  isolines/crossings.cpp
  isolines/face_selection.cpp
  isolines/hidden_loops.cpp
  isolines/power_face.cpp
  isolines/refinement.cpp
  isolines/singular_points.cpp
  isolines/tolerance.cpp
  isolines/chaining.cpp
  isolines/statistics.cpp
  power_diagram.cpp
  plm.cpp
  cut_mesh.cpp
  cut/inputs.cpp
  cut/face.cpp
  cut/bands.cpp
)
target_link_libraries(isoslice_core PUBLIC isoslice_base PRIVATE CGAL::CGAL isoslice_warnings)

# isoslice_fields: fields with no closed form (sampled data, distances,
# geodesics; core/fields/<kind>.h each). Every .cpp in fields/ except the
# expression language and the grid belongs here, so adding a field kind needs
# no edit.
file(GLOB ISOSLICE_FIELD_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fields/*.cpp)
list(FILTER ISOSLICE_FIELD_SOURCES EXCLUDE REGEX "/fields/(expression|builtins|grid)\\.cpp$")
if(ISOSLICE_FIELD_SOURCES)
  add_library(isoslice_fields STATIC ${ISOSLICE_FIELD_SOURCES})
else()
  add_library(isoslice_fields INTERFACE)
endif()
# The heat method of the geodesic field solves its linear systems with Eigen.
find_package(Eigen3 3.1.0 REQUIRED)
include(CGAL_Eigen3_support)
if(ISOSLICE_FIELD_SOURCES)
  target_link_libraries(isoslice_fields PUBLIC isoslice_core
                        PRIVATE CGAL::CGAL CGAL::Eigen3_support isoslice_warnings)
else()
  target_link_libraries(isoslice_fields INTERFACE isoslice_core)
endif()
