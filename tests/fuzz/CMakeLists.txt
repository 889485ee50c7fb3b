# libFuzzer targets (-DISOSLICE_FUZZ=ON, clang only). The top-level
# CMakeLists instruments our libraries with the same sanitizers in this
# configuration (isoslice_warnings), so the targets link them as they are;
# each target adds libFuzzer's main. Run them with tests/fuzz/run-fuzz.sh,
# which lists them (ISOSLICE_FUZZ_TARGETS) and their seed corpora in
# tests/fuzz/corpus/<target>/.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(WARNING "ISOSLICE_FUZZ needs clang (libFuzzer); fuzz targets skipped")
  return()
endif()

# isoslice_fuzz_target(NAME LIBS...): tests/fuzz/NAME.cpp with libFuzzer.
function(isoslice_fuzz_target name)
  add_executable(${name} ${name}.cpp)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name} PRIVATE ${ARGN} isoslice_warnings)
endfunction()

isoslice_fuzz_target(expression_fuzz isoslice_base)
isoslice_fuzz_target(mesh_io_fuzz isoslice_base)
isoslice_fuzz_target(field_io_fuzz isoslice_fields isoslice_base)
isoslice_fuzz_target(core_fuzz isoslice_fields isoslice_core isoslice_base)
# The server's input side, without its gRPC service and HTTP endpoints: the
# sources of isoslice_server that it drives are compiled in (instrumented
# the same way), not the whole library.
find_package(spdlog REQUIRED)
isoslice_fuzz_target(wire_fuzz isoslice_render isoslice_wire isoslice_proto isoslice_fields
                     isoslice_core isoslice_base spdlog::spdlog)
target_sources(wire_fuzz PRIVATE
  ${PROJECT_SOURCE_DIR}/server/admission.cpp
  ${PROJECT_SOURCE_DIR}/server/job.cpp
  ${PROJECT_SOURCE_DIR}/server/mesh_cache.cpp
  ${PROJECT_SOURCE_DIR}/server/status.cpp)

# Writes the seed corpora but the expression's: fuzz_make_seeds
# tests/fuzz/corpus tests/data (run by hand when an input format changes;
# the corpora are committed).
add_executable(fuzz_make_seeds make_seeds.cpp)
target_include_directories(fuzz_make_seeds PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(fuzz_make_seeds PRIVATE isoslice_wire isoslice_proto isoslice_base isoslice_warnings)
