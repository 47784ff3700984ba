# Where a test lives: tests/<folder>/ holds the tests (unit and integration) of the
# source folder of the same name; tests/integration/ the runs across several of them
# (tests/README.md).
include(${PROJECT_SOURCE_DIR}/cmake/PeaTest.cmake)
set(PEA_TEST_PORT_BASE 7710 CACHE STRING "first multicast port of the integration tests")
add_subdirectory(integration)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/vcan/CMakeLists.txt)
  add_subdirectory(vcan)
endif()

# Each component's own tests (unit and integration), in tests/<component>/.
foreach(component common lcmtypes hysteresis plant controller logger daq_bridge distributed spy report faults narx bench tools fmi)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${component}/CMakeLists.txt)
    add_subdirectory(${component})
  endif()
endforeach()

# Fuzzing: the targets live in a clang build of their own (-DPEA_FUZZ=ON); this
# build runs them for a bounded time through run_fuzz.sh (label fuzz).
if(PEA_FUZZ)
  add_subdirectory(fuzz)
else()
  set(PEA_FUZZ_SECONDS 10 CACHE STRING "seconds per fuzz target in the ctest run")
  add_test(NAME fuzz_bounded COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run_fuzz.sh
    ${PROJECT_BINARY_DIR}/fuzz-build ${PEA_FUZZ_SECONDS} ${lcm_DIR})
  set_tests_properties(fuzz_bounded PROPERTIES LABELS fuzz TIMEOUT 1200 SKIP_RETURN_CODE 77)
endif()
