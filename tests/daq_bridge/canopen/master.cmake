# daq_bridge as CANopen master (daq_bridge/canopen_master.*, canopen_setup.py): label
# canopen on every test; the vcan ones vcan too.
set(master_here ${CMAKE_CURRENT_SOURCE_DIR})
set(bridge_ini ${PROJECT_SOURCE_DIR}/config/can/bridge.ini)
set(canopen_ini ${PROJECT_SOURCE_DIR}/config/canopen/bridge_canopen.ini)

# Host, no bus: the resolved table with the CANopen objects and the budget; refusals at
# start (EDS lacking an object, a channel its PDO cannot carry, [dbc] as well, a value
# range INT16 cannot carry, a loop above the bus-load limit), each naming the object.
set(bridge $<TARGET_FILE:daq_bridge>)
pea_expect_test(canopen_print_config LABELS canopen unit EXIT 0
  OUTPUT "^frames .CANopen CiA 401 PDOs of .canopen.., bus load 20.6 % of 1000000 bit/s:.SETPOINT +RPDO1_node2 0x202 classic 2 bytes at 1000 Hz.*voltage +RPDO1_node2.0x6411sub1 +0.16 Intel +signed +scale 0.004578754579.*SAMPLE +TPDO1_node3 0x183 classic 2 bytes at 1000 Hz.*position +TPDO1_node3.0x6401sub1 +0.16 Intel +signed +scale 1e-08.*SYNC +0x080, 0 bytes, at 1000 Hz.*0x1600:01 = 0x64110110.*0x1A00:01 = 0x64010110.*0x1017 = 100 ms.*SYNC 55 . TPDO 75 . RPDO 75 worst-case bits = 205.0 us on the wire at 1000000 bit/s.*bus load 20.6 % at 1000 Hz; at most 2920 Hz within max_bus_load 60 %"
  COMMAND ${bridge} --config ${bridge_ini} --config ${canopen_ini} --print-config)
# (0.6 x 1e6 bit/s - 2 x 65 bits x 10 Hz heartbeats) / (55 + 75 + 75) bits = 2920 Hz.
pea_expect_test(canopen_refuses_bus_overload LABELS canopen unit EXIT 2
  OUTPUT "SYNC loop at 3000 Hz loads the bus 61.6 %.*at 1000000 bit/s it runs at most 2920 Hz"
  COMMAND ${bridge} --config ${bridge_ini} --config ${canopen_ini} --config ${master_here}/loop_3kHz.ini
          --check-config)
pea_expect_test(canopen_refuses_int16_range LABELS canopen unit EXIT 2
  OUTPUT "int16_range.ini:3: .canopen. RPDO1_node2.0x6411sub1 .16-bit signed, raw -32768..32767: -150.002..149.998 V. cannot carry .supervisor. max_V = 150 V"
  COMMAND ${bridge} --config ${bridge_ini} --config ${canopen_ini} --config ${master_here}/int16_range.ini
          --check-config)
function(canopen_eds_test name exit variant output)
  pea_expect_test(${name} LABELS canopen unit EXIT ${exit} OUTPUT "${output}"
    COMMAND ${PEA_PYTHON} ${master_here}/eds_refusal.py ${bridge} ${bridge_ini} ${canopen_ini}
            ${PROJECT_SOURCE_DIR}/config/canopen/pea_cia401.eds ${variant})
endfunction()
canopen_eds_test(canopen_eds_accepted 0 ok "configuration ok: bus load 20.6 % of 1000000 bit/s")
canopen_eds_test(canopen_refuses_eds_without_tpdo_mapping 2 no_tpdo_mapping
  "TMP/module.eds: node 3 .AI.: the EDS has no object 0x1A00 .TPDO1 needs it.")
canopen_eds_test(canopen_refuses_ao_not_int16 2 ao_int8
  "TMP/module.eds: node 2 .AO.: 0x6411:01 'Analog output 1' is data type 0x0002, not INT16 .0x0003.: RPDO1 maps 16 bits")
canopen_eds_test(canopen_refuses_ai_not_mappable 2 ai_not_mappable
  "TMP/module.eds: node 3 .AI.: 0x6401:01 'Analog input 1' is not PDO-mappable .PDOMapping=0.: TPDO1 cannot carry the channel")
canopen_eds_test(canopen_refuses_dbc_too 2 dbc_too
  "bridge_canopen.ini:12: .canopen. and .dbc. .TMP/dbc.ini:3. exclude each other: a board speaks one or the other")

# The periodic path (SYNC, NMT, heartbeats, EMCY) on a fake bus and clock.
pea_unit_test(test_canopen_master SOURCES ${master_here}/test_canopen_master.c LIBS pea_bridge)
target_include_directories(test_canopen_master PRIVATE ${master_here}/..) # fake_bus.h
set_tests_properties(test_canopen_master PROPERTIES LABELS "canopen;unit")


# ./hil doctor --bridge-config: the interface up (lo), the CANopen rig refused at 3 kHz.
pea_expect_test(canopen_doctor_bridge_config LABELS canopen unit EXIT 1
  OUTPUT "OK  . interface lo: exists and is up.*FAIL. mapping .CANopen.: .*at most 2920 Hz.*1 ok, 0 warnings, 1 failures"
  COMMAND ${CMAKE_COMMAND} -E env PEA_BUILD=${PROJECT_BINARY_DIR} PYTHONPATH=${PROJECT_BINARY_DIR}/python
          ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/doctor.py --bridge-config ${bridge_ini} --bridge-config ${canopen_ini}
          --bridge-config ${master_here}/loop_3kHz.ini --bridge-config ${master_here}/doctor_lo.ini)
pea_expect_test(canopen_doctor_missing_interface LABELS canopen unit EXIT 1
  OUTPUT "FAIL. interface can0: does not exist.*OK  . mapping .CANopen.: daq_bridge: configuration ok"
  COMMAND ${CMAKE_COMMAND} -E env PEA_BUILD=${PROJECT_BINARY_DIR} PYTHONPATH=${PROJECT_BINARY_DIR}/python
          ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/doctor.py --bridge-config ${bridge_ini} --bridge-config ${canopen_ini})

include(${master_here}/master_vcan.cmake)
