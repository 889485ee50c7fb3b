# isoslice-bench: prints accuracy / per-phase timing tables (see
# deploy/run-bench.sh). A plain program, not a ctest test: timings depend on
# the machine and must not fail a build.
add_executable(isoslice-bench isoline_bench.cpp)
target_link_libraries(isoslice-bench PRIVATE isoslice_fields isoslice_core isoslice_warnings)
