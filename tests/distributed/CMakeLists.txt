# Separate machines: plant_sim, controller and logger in three network namespaces
# joined by a Linux bridge, LCM udpm with ttl=1; and the same with 5 % packet loss.
math(EXPR port_clean "${PEA_TEST_PORT_BASE} + 30")
math(EXPR port_lossy "${PEA_TEST_PORT_BASE} + 31")
add_test(NAME distributed_three_hosts COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/three_hosts.sh
  ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/out ${port_clean})
add_test(NAME distributed_three_hosts_5pct_loss COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/three_hosts.sh
  ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/out ${port_lossy} --loss 5)
set_tests_properties(distributed_three_hosts distributed_three_hosts_5pct_loss PROPERTIES
  LABELS distributed SKIP_RETURN_CODE 77 TIMEOUT 300)

# Timing-sensitive (real-time pacing, kill -9 timing): run alone, not beside other tests.
set_tests_properties(distributed_three_hosts distributed_three_hosts_5pct_loss PROPERTIES RUN_SERIAL TRUE)
