# isoslice-load: the load tester (ghz / perf_analyzer style). It goes
# through the client library, so several addresses are balanced as for any
# client; cairo draws its latency plot.
add_executable(isoslice-load main.cpp load_config.cpp runner.cpp report.cpp plot.cpp)
target_link_libraries(isoslice-load PRIVATE isoslice_client isoslice_base PkgConfig::CAIRO absl::status
                      isoslice_warnings)
