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
  OUTPUT "device_vcan.ini:[0-9]+: .canopen. and .dbc. .[^ ]*motorola_12bit.ini:[0-9]+. together"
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
