# Fault injection (label faults; docs/faults.md): kill -9 of each simulated node in
# turn and a signing controller's restart (kill9.py), and forged / replayed commands
# from another network namespace (forged_netns.sh). Ports: PEA_TEST_PORT_BASE + 160..189.
math(EXPR port_forged "${PEA_TEST_PORT_BASE} + 160")
math(EXPR port_kill9 "${PEA_TEST_PORT_BASE} + 161")
add_test(NAME faults_forged_commands_netns COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/forged_netns.sh
  ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/out ${port_forged})
add_test(NAME faults_kill9_each_node COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/kill9.py
  --build ${PROJECT_BINARY_DIR} --port ${port_kill9} --out ${CMAKE_CURRENT_BINARY_DIR}/out)
set_tests_properties(faults_kill9_each_node PROPERTIES
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python")
set_tests_properties(faults_forged_commands_netns faults_kill9_each_node PROPERTIES
  LABELS faults SKIP_RETURN_CODE 77 TIMEOUT 120)

# Timing-sensitive (real-time pacing, kill -9 timing): run alone, not beside other tests.
set_tests_properties(faults_kill9_each_node faults_forged_commands_netns PROPERTIES RUN_SERIAL TRUE)
