find_package(GTest REQUIRED)

# isoslice_test(NAME LIBS...): tests/NAME.cpp linked with gtest_main and LIBS,
# registered with ctest test by test.
include(GoogleTest)
add_library(isoslice_test_support STATIC support/test_support.cpp)
target_link_libraries(isoslice_test_support PUBLIC isoslice_base GTest::gtest PRIVATE isoslice_warnings)
# Every test also links isoslice_test_support (tests/support/test_support.h).
function(isoslice_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN} isoslice_test_support GTest::gtest GTest::gtest_main
                        isoslice_warnings)
  target_compile_definitions(${name} PRIVATE
    ISOSLICE_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data"
    ISOSLICE_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

if(ISOSLICE_BUILD_TESTS)
  isoslice_test(parallel_test isoslice_base)
  isoslice_test(mesh_io_test isoslice_base)
  isoslice_test(expression_test isoslice_base)
  isoslice_test(edge_table_test isoslice_core)
  isoslice_test(isolines_test isoslice_fields isoslice_core)
  # The extraction's stages one by one, through core/isolines/stages.h.
  isoslice_test(isolines_stages_test isoslice_core)
  isoslice_test(power_diagram_test isoslice_core)
  isoslice_test(plm_test isoslice_core)
  isoslice_test(polyline_io_test isoslice_core)
  isoslice_test(cut_mesh_test isoslice_fields isoslice_core)
  isoslice_test(shards_test isoslice_fields)
  isoslice_test(render_test isoslice_render)
  if(TARGET isoslice-server)
    # Starts the real build/bin/isoslice-server (ISOSLICE_BIN_DIR).
    isoslice_test(server_test isoslice_wire isoslice_proto isoslice_fields isoslice_core PkgConfig::HTTPLIB)
    add_dependencies(server_test isoslice-server)
  endif()
  # One test per field kind: tests/fields_<kind>_test.cpp.
  file(GLOB field_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fields_*_test.cpp)
  foreach(test_source ${field_tests})
    get_filename_component(test_name ${test_source} NAME_WE)
    isoslice_test(${test_name} isoslice_fields)
  endforeach()
  # A second-language client: Python stubs generated from proto/ at test time.
  add_test(NAME python_client_test
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/python_client_test.sh
                   ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} ${PROJECT_SOURCE_DIR})
  set_tests_properties(python_client_test PROPERTIES TIMEOUT 300)
  if(TARGET isoslice-server)
    # Trickling and idle clients of the metrics port (issue 14, defect 5).
    add_test(NAME metrics_slow_clients_test
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/metrics_slow_clients_test.sh
                     ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} ${PROJECT_SOURCE_DIR})
    set_tests_properties(metrics_slow_clients_test PROPERTIES TIMEOUT 120)
  endif()
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh)
    add_test(NAME cli_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh
             ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} ${CMAKE_CURRENT_SOURCE_DIR}/data)
  endif()
  # The client library; its tests against real servers skip if none is built.
  isoslice_test(client_test isoslice_client isoslice_core)
  if(TARGET isoslice-server)
    add_dependencies(client_test isoslice-server)
  endif()
  if(TARGET isoslice-server AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/remote_cli_test.sh)
    # The CLI's --server mode against real isoslice-server processes.
    add_test(NAME remote_cli_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/remote_cli_test.sh
             ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} ${CMAKE_CURRENT_SOURCE_DIR}/data)
    set_tests_properties(remote_cli_test PROPERTIES TIMEOUT 600)
  endif()
  if(TARGET isoslice-load AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/load_test.sh)
    # isoslice-load against real servers; exit 77 (skipped) if no server is built.
    add_test(NAME load_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/load_test.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
    set_tests_properties(load_test PROPERTIES TIMEOUT 180 SKIP_RETURN_CODE 77)
  endif()
  if(TARGET isoslice-load AND TARGET isoslice-server)
    # Three replicas under one round_robin load: fair shares from /metrics, a
    # SIGKILLed replica loses no job, a restarted one gets work again.
    add_test(NAME replicas_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/replicas_test.sh
             ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
    set_tests_properties(replicas_test PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)
  endif()
endif()

if(ISOSLICE_BUILD_BENCH AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
if(ISOSLICE_FUZZ)
  add_subdirectory(fuzz)
endif()
