# libFuzzer targets (-DISOSLICE_FUZZ=ON, clang only). The expression sources
# are compiled straight into the target so they get the sanitizer flags too;
# isoslice_base stays uninstrumented. Run with tests/fuzz/run-fuzz.sh.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(WARNING "ISOSLICE_FUZZ needs clang (libFuzzer); fuzz targets skipped")
  return()
endif()

add_executable(expression_fuzz
  expression_fuzz.cpp
  ${PROJECT_SOURCE_DIR}/core/fields/expression.cpp
  ${PROJECT_SOURCE_DIR}/core/fields/builtins.cpp
)
target_include_directories(expression_fuzz PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_options(expression_fuzz PRIVATE
  -g -fno-omit-frame-pointer
  -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
target_link_options(expression_fuzz PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(expression_fuzz PRIVATE isoslice_warnings)
