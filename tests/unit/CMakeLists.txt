# One cmocka executable per module, label unit.
function(pea_unit_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} PkgConfig::CMOCKA ${MATH_LIBRARY})
  pea_warnings(${name})
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS unit)
endfunction()

pea_unit_test(test_bouc_wen SOURCES test_bouc_wen.c LIBS pea_hysteresis)
pea_unit_test(test_plant SOURCES test_plant.c LIBS pea_plant)
pea_unit_test(test_pid SOURCES test_pid.c LIBS pea_control)
pea_unit_test(test_metrics SOURCES test_metrics.c LIBS pea_control)
pea_unit_test(test_reference SOURCES test_reference.c LIBS pea_control)
pea_unit_test(test_streams SOURCES test_streams.c LIBS pea_logger)
pea_unit_test(test_ini SOURCES test_ini.c LIBS pea_plant)
pea_unit_test(test_node SOURCES test_node.c LIBS pea_node)
pea_unit_test(test_wire SOURCES test_wire.c LIBS pea_lcmtypes)
pea_unit_test(test_auth SOURCES test_auth.c LIBS pea_node)
# pea_node's direct receive against stock liblcm on a real udpm group (loopback,
# ttl=0; needs the multicast route, as the integration tests do): PEA_TEST_PORT_BASE + 210.
set(PEA_TEST_PORT_BASE 7710 CACHE STRING "first multicast port of the integration tests")
math(EXPR node_direct_port "${PEA_TEST_PORT_BASE} + 210")
pea_unit_test(test_node_direct SOURCES test_node_direct.c LIBS pea_node)
target_compile_definitions(test_node_direct PRIVATE
  PEA_TEST_URL="udpm://239.255.76.67:${node_direct_port}?ttl=0")

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/hysteresis/CMakeLists.txt)
  add_subdirectory(hysteresis)
endif()
