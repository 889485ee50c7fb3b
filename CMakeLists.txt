cmake_minimum_required(VERSION 3.22)
project(isoslice VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(ISOSLICE_WERROR "Treat warnings as errors" OFF)
set(ISOSLICE_SANITIZE "" CACHE STRING "Sanitizers: '', 'address;undefined' or 'thread'")
option(ISOSLICE_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(ISOSLICE_BUILD_TESTS "Build tests" ON)
option(ISOSLICE_BUILD_BENCH "Build benchmark programs" ON)

# Warnings and sanitizers go on our own targets only, through this interface.
add_library(isoslice_warnings INTERFACE)
target_compile_options(isoslice_warnings INTERFACE -Wall -Wextra)
# Debug builds check every index into a standard container (a "none"
# sentinel used as an index stops there, not in memory it does not own).
target_compile_definitions(isoslice_warnings INTERFACE $<$<CONFIG:Debug>:_GLIBCXX_ASSERTIONS>)
if(ISOSLICE_WERROR)
  target_compile_options(isoslice_warnings INTERFACE -Werror)
endif()
# With clang, UBSan stops at its first report (as ASan and TSan do), so no
# test passes with one, and tests/sanitizers/ubsan-ignorelist.txt leaves out
# the third-party report it would stop at. gcc has no ignore list: there
# UBSan reports and goes on (server_test reads the server's reports).
set(_isoslice_ignorelist ${PROJECT_SOURCE_DIR}/tests/sanitizers/ubsan-ignorelist.txt)
if(ISOSLICE_SANITIZE)
  string(REPLACE ";" "," _san "${ISOSLICE_SANITIZE}")
  target_compile_options(isoslice_warnings INTERFACE -fsanitize=${_san} -fno-omit-frame-pointer)
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang" AND _san MATCHES "undefined")
    target_compile_options(isoslice_warnings INTERFACE
      -fno-sanitize-recover=undefined -fsanitize-ignorelist=${_isoslice_ignorelist})
  endif()
  target_link_options(isoslice_warnings INTERFACE -fsanitize=${_san})
endif()
# The fuzz build instruments every library of ours the way the targets are
# (libFuzzer's coverage of our own code, tests/fuzz/coverage-ignorelist.txt;
# ASan, UBSan with no recovery, libstdc++'s bounds checks), so a finding deep in core/ or server/ is reported where it happens
# and guides the fuzzer; the targets add -fsanitize=fuzzer at link time
# (tests/fuzz/CMakeLists.txt).
if(ISOSLICE_FUZZ AND CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  target_compile_options(isoslice_warnings INTERFACE
    -g -fno-omit-frame-pointer -D_GLIBCXX_ASSERTIONS
    -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fsanitize-ignorelist=${_isoslice_ignorelist}
    -fsanitize-coverage-ignorelist=${PROJECT_SOURCE_DIR}/tests/fuzz/coverage-ignorelist.txt)
  target_link_options(isoslice_warnings INTERFACE -fsanitize=address,undefined)
endif()

find_package(Threads REQUIRED)

add_subdirectory(core)
add_subdirectory(proto)
add_subdirectory(render)
add_subdirectory(server)
add_subdirectory(client)

if(ISOSLICE_BUILD_TESTS OR ISOSLICE_BUILD_BENCH OR ISOSLICE_FUZZ)
  enable_testing()
  add_subdirectory(tests)
endif()
