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
if(ISOSLICE_WERROR)
  target_compile_options(isoslice_warnings INTERFACE -Werror)
endif()
if(ISOSLICE_SANITIZE)
  string(REPLACE ";" "," _san "${ISOSLICE_SANITIZE}")
  target_compile_options(isoslice_warnings INTERFACE -fsanitize=${_san} -fno-omit-frame-pointer)
  target_link_options(isoslice_warnings INTERFACE -fsanitize=${_san})
endif()

find_package(Threads REQUIRED)

add_subdirectory(core)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)

if(ISOSLICE_BUILD_TESTS OR ISOSLICE_BUILD_BENCH OR ISOSLICE_FUZZ)
  enable_testing()
  add_subdirectory(tests)
endif()
