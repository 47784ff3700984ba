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

# The logger's integrity (issue 17.1, 17.7): a datagram LCM's log readers would stop at
# is refused and counted, and every reader of ours refuses a torn log unless told
# (--accept-torn); forged seqs, (channel, source) pairs and malformed datagrams leave
# the logger's counters true. Ports: PEA_TEST_PORT_BASE + 180..182.
math(EXPR port_refuses "${PEA_TEST_PORT_BASE} + 180")
math(EXPR port_refuses_player "${PEA_TEST_PORT_BASE} + 181")
math(EXPR port_counters "${PEA_TEST_PORT_BASE} + 182")
get_filename_component(lcm_prefix "${lcm_DIR}/../../.." ABSOLUTE)
set(logger_test_env "PYTHONPATH=${PROJECT_BINARY_DIR}/python:${PROJECT_SOURCE_DIR}/tests/logger")
add_test(NAME faults_log_refuses_bad_channel COMMAND ${PEA_PYTHON}
  ${CMAKE_CURRENT_SOURCE_DIR}/log_refuses_bad_channel.py --build ${PROJECT_BINARY_DIR}
  --logplayer ${lcm_prefix}/bin/lcm-logplayer --port ${port_refuses} --player-port ${port_refuses_player}
  --export ${PROJECT_SOURCE_DIR}/tools/export_log.py --out ${CMAKE_CURRENT_BINARY_DIR}/out)
add_test(NAME faults_logger_counter_trust COMMAND ${PEA_PYTHON}
  ${CMAKE_CURRENT_SOURCE_DIR}/logger_counter_trust.py --build ${PROJECT_BINARY_DIR} --port ${port_counters}
  --out ${CMAKE_CURRENT_BINARY_DIR}/out)
set_tests_properties(faults_log_refuses_bad_channel faults_logger_counter_trust PROPERTIES
  LABELS faults TIMEOUT 120 ENVIRONMENT "${logger_test_env}")

# A script of cases (CASE --build --port --out), one test faults_<prefix>_<case> each,
# on ports PEA_TEST_PORT_BASE + first_port, + 1, ...
function(faults_cases script prefix first_port)
  set(offset ${first_port})
  foreach(case IN LISTS ARGN)
    math(EXPR port "${PEA_TEST_PORT_BASE} + ${offset}")
    math(EXPR offset "${offset} + 1")
    add_test(NAME faults_${prefix}_${case} COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/${script} ${case}
      --build ${PROJECT_BINARY_DIR} --port ${port} --out ${CMAKE_CURRENT_BINARY_DIR}/out)
    set_tests_properties(faults_${prefix}_${case} PROPERTIES LABELS faults TIMEOUT 300
      ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python")
  endforeach()
endfunction()

# Control-plane trust (issue 17.3-17.5): forged samples, events and heartbeats;
# recordings replayed into a fresh plant; a second controller, a second sender of
# samples, a forged logger status (control_trust.py). Ports: PEA_TEST_PORT_BASE + 162..165, 168.
faults_cases(control_trust.py trust 162 forged replay second second_sensor)
faults_cases(control_trust.py trust 168 logger_status)

# Malformed traffic from a raw socket on a running lockstep loop (garbage.py): every
# node publishes what it refused (heartbeat rx_bad, messages_malformed); LC03
# fragments that do not tile their message are dropped and counted, never delivered.
# Ports: PEA_TEST_PORT_BASE + 166..167.
faults_cases(garbage.py garbage 166 counters fragments)

# A 3 s SIGSTOP of each node, lockstep and real time (stall.py): the loop goes on with
# nothing lost, or the run ends failed saying what it lost.
set(stall_port 183) # PEA_TEST_PORT_BASE + 183..188
foreach(mode lockstep realtime)
  foreach(victim plant_sim controller logger)
    math(EXPR port "${PEA_TEST_PORT_BASE} + ${stall_port}")
    math(EXPR stall_port "${stall_port} + 1")
    add_test(NAME faults_stall_${mode}_${victim} COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/stall.py
      --build ${PROJECT_BINARY_DIR} --port ${port} --out ${CMAKE_CURRENT_BINARY_DIR}/out --mode ${mode}
      --victim ${victim})
    set_tests_properties(faults_stall_${mode}_${victim} PROPERTIES LABELS faults TIMEOUT 180 RUN_SERIAL TRUE
      ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python")
  endforeach()
endforeach()

