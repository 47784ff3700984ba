# board_emulator's CiA 401 device: its EDS as a peer CANopen stack reads it.
set(device_here ${CMAKE_CURRENT_SOURCE_DIR})
set(canopen_eds ${PROJECT_SOURCE_DIR}/config/canopen/pea_cia401.eds)

# The EDS loads in python-canopen with every object of the contract, typed as CiA 301/401 say.
pea_expect_test(canopen_device_eds LABELS canopen unit EXIT 0
  OUTPUT "EDS ok: 22 objects of the contract"
  COMMAND ${PEA_PYTHON} ${device_here}/device_eds.py ${canopen_eds})

# board_emulator as a CiA 401 module against python-canopen as master over vcan0 (one
# VM boot): SDO identity, 0x1017, PDO configuration read back, NMT start/stop in the
# heartbeat, the plant's plateaus against the Bouc-Wen closed form, the board
# watchdog, EMCYs (out of range, injected), SDO aborts of bad mappings (device_vcan.py).
set(device_out ${CMAKE_CURRENT_BINARY_DIR}/device_vcan_out)
file(MAKE_DIRECTORY ${device_out})
pea_expect_test(canopen_device_vcan LABELS canopen vcan EXIT 0 OUTPUT "device_vcan: 19 checks passed"
  COMMAND ${PEA_RUN_IN_VCAN} ${PEA_PYTHON} ${device_here}/device_vcan.py --build ${PROJECT_BINARY_DIR}
          --source ${PROJECT_SOURCE_DIR} --out ${device_out} TIMEOUT 900)
# RUN_SERIAL: the VM keeps pace only when nothing else competes for the two cores.
set_tests_properties(canopen_device_vcan PROPERTIES WORKING_DIRECTORY ${device_out} RUN_SERIAL TRUE)

# [canopen] refusals of board_emulator, with file:line.
pea_expect_test(canopen_device_refuses_dbc_too LABELS canopen unit EXIT 2
  OUTPUT "device_vcan.ini:[0-9]+: .canopen. and .dbc. .[^ ]*motorola_12bit.ini:[0-9]+. exclude each other"
  COMMAND $<TARGET_FILE:board_emulator> --config ${PROJECT_SOURCE_DIR}/config/can/bridge.ini
          --config ${device_here}/device_vcan.ini --config ${device_here}/../dbc/motorola_12bit.ini --duration-s 1)

# The node and its plant coupling through frames, with an injected clock (cmocka).
pea_unit_test(canopen_device_node SOURCES ${device_here}/device_test_canopen.c LIBS pea_emulator)
set_tests_properties(canopen_device_node PROPERTIES LABELS "canopen;unit")

# board_emulator takes the bridge's own CANopen INIs, keys of the master's included
# (sdo_timeout_ms): the configuration loads, then the CAN interface is what is missing.
pea_expect_test(canopen_device_takes_bridge_ini LABELS canopen unit EXIT 3
  OUTPUT "board_emulator: cannot open CAN: .*no_such_can"
  COMMAND $<TARGET_FILE:board_emulator> --config ${PROJECT_SOURCE_DIR}/config/can/bridge.ini
          --config ${PROJECT_SOURCE_DIR}/config/canopen/bridge_canopen.ini --config ${device_here}/vcan_canopen.ini
          --interface no_such_can --duration-s 1)

# The closed loop through CANopen (one VM boot, device_loop.py): the plant behind
# board_emulator as two CiA 401 modules <-vcan0-> daq_bridge as master <-LCM-> the
# controller, at vcan_canopen.ini's 10 Hz; device_check_loop.py judges the recording on
# the host. Tracking bounds near what a loaded 2-core host gives (load 8-10): rms 25-30
# um; max 39-47 um, 112 um in a run whose controller stalled 0.9 s in the VM (the sine
# moves 63 um/s). A bridge gain of 200 instead of 218.4 fails the RPDOs.
math(EXPR device_loop_port "${PEA_TEST_PORT_BASE} + 104")
set(device_loop_out ${CMAKE_CURRENT_BINARY_DIR}/device_loop_out)
add_test(NAME canopen_device_loop_run COMMAND ${CMAKE_COMMAND} -E env PEA_VCAN_OUT=${device_loop_out}
  PEA_VCAN_TIMEOUT=1500 ${PROJECT_SOURCE_DIR}/tests/daq_bridge/run_scenario.sh ${PEA_RUN_IN_VCAN} ${PEA_PYTHON}
  ${device_here}/device_loop.py --build ${PROJECT_BINARY_DIR} --source ${PROJECT_SOURCE_DIR} --out ${device_loop_out}
  --lcm-url "udpm://239.255.76.67:${device_loop_port}?ttl=0")
set_tests_properties(canopen_device_loop_run PROPERTIES LABELS "canopen;vcan" SKIP_RETURN_CODE 77 TIMEOUT 1600
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} FIXTURES_SETUP canopen_device_loop RUN_SERIAL TRUE)
# The check prints its one line and exits 0 pass, 1 fail, 77 when the run was skipped.
add_test(NAME canopen_device_loop COMMAND ${CMAKE_COMMAND} -E env PEA_PYTHONPATH=${PROJECT_BINARY_DIR}/python
  ${PEA_PYTHON} ${device_here}/device_check_loop.py --out ${device_loop_out}
  --rig-ini ${PROJECT_SOURCE_DIR}/config/canopen/bridge_canopen.ini --max-rms-um 40 --max-error-um 150)
set_tests_properties(canopen_device_loop PROPERTIES LABELS "canopen;vcan" SKIP_RETURN_CODE 77
  FIXTURES_REQUIRED canopen_device_loop)
