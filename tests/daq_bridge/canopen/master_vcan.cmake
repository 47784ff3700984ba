# daq_bridge as CANopen master over vcan (label canopen;vcan): included by master.cmake.
# vcan: one VM boot runs vcan_canopen.py (the python-canopen peer, two bridge refusals,
# two runs); check_canopen.py judges each reaction on the host.
math(EXPR canopen_port "${PEA_TEST_PORT_BASE} + 103")
set(canopen_out ${CMAKE_CURRENT_BINARY_DIR}/vcan_canopen_out)
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME vcan_canopen_run COMMAND ${CMAKE_COMMAND} -E env PEA_VCAN_OUT=${canopen_out} PEA_VCAN_TIMEOUT=2400
  ${PROJECT_SOURCE_DIR}/tests/daq_bridge/run_scenario.sh ${PEA_RUN_IN_VCAN} ${PEA_PYTHON} ${master_here}/vcan_canopen.py
  --build ${PROJECT_BINARY_DIR} --source ${PROJECT_SOURCE_DIR} --out ${canopen_out}
  --lcm-url "udpm://239.255.76.67:${canopen_port}?ttl=0" --python-path ${PROJECT_BINARY_DIR}/python)
set_tests_properties(vcan_canopen_run PROPERTIES LABELS "canopen;vcan" SKIP_RETURN_CODE 77 TIMEOUT 2500
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} FIXTURES_SETUP vcan_canopen RUN_SERIAL TRUE)

# One test per property of the recording (check_canopen.py CHECK). jitter: the SYNC's
# period deviation p99 bound is what the TCG VM holds on a loaded host (docs/faults.md).
foreach(c sdo nmt rpdo tpdo jitter emcy nmt_stopped lost refuse_mapping refuse_silent)
  add_test(NAME vcan_canopen_${c} COMMAND ${py} ${master_here}/check_canopen.py --out ${canopen_out} ${c})
  set_tests_properties(vcan_canopen_${c} PROPERTIES LABELS "canopen;vcan" SKIP_RETURN_CODE 77
    FIXTURES_REQUIRED vcan_canopen)
endforeach()
