# daq_bridge tests: unit (cmocka, and the DBC against cantools) and vcan (one scenario
# in run_in_vcan.sh, judged on the host by several checks).
set(here ${CMAKE_CURRENT_SOURCE_DIR})
set(py env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON})

foreach(t can_protocol supervisor bridge)
  add_executable(test_${t} test_${t}.c)
  target_include_directories(test_${t} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(test_${t} PRIVATE pea_bridge PkgConfig::CMOCKA ${MATH_LIBRARY})
  pea_warnings(test_${t})
  add_test(NAME bridge_${t} COMMAND test_${t})
  set_tests_properties(bridge_${t} PROPERTIES LABELS unit)
endforeach()

add_executable(test_emulator test_emulator.c)
target_include_directories(test_emulator PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(test_emulator PRIVATE pea_emulator PkgConfig::CMOCKA ${MATH_LIBRARY})
pea_warnings(test_emulator)
add_test(NAME bridge_emulator COMMAND test_emulator)
set_tests_properties(bridge_emulator PROPERTIES LABELS unit)

# Hand-written pack/unpack against cantools' reading of config/can/pea.dbc, both ways.
add_executable(can_vectors can_vectors.c)
target_link_libraries(can_vectors PRIVATE pea_bridge)
pea_warnings(can_vectors)
add_test(NAME bridge_pack_matches_cantools COMMAND ${PEA_PYTHON} ${here}/check_dbc.py
  --vectors $<TARGET_FILE:can_vectors> --dbc ${PROJECT_SOURCE_DIR}/config/can/pea.dbc
  --fd-dbc ${PROJECT_SOURCE_DIR}/config/can/pea_fd.dbc)
# The committed DBCs are the ones the default configuration (classic) and bridge_fd.ini
# (CAN FD) describe.
add_test(NAME bridge_dbc_is_current COMMAND ${CMAKE_COMMAND} -DBRIDGE=$<TARGET_FILE:daq_bridge>
  -DINI=${PROJECT_SOURCE_DIR}/config/can/bridge.ini -DDBC=${PROJECT_SOURCE_DIR}/config/can/pea.dbc
  -P ${here}/check_dbc_current.cmake)
add_test(NAME bridge_fd_dbc_is_current COMMAND ${CMAKE_COMMAND} -DBRIDGE=$<TARGET_FILE:daq_bridge>
  -DINI=${PROJECT_SOURCE_DIR}/config/can/bridge.ini -DINI2=${PROJECT_SOURCE_DIR}/config/can/bridge_fd.ini
  -DDBC=${PROJECT_SOURCE_DIR}/config/can/pea_fd.dbc -P ${here}/check_dbc_current.cmake)
set_tests_properties(bridge_pack_matches_cantools bridge_dbc_is_current bridge_fd_dbc_is_current
  PROPERTIES LABELS unit)
# A configuration above the bus-load limit is refused with the numbers; the same rates
# fit in CAN FD at 1/5 Mbit/s (56 us per worst-case frame, can_protocol.h).
pea_expect_test(bridge_refuses_bus_overload LABELS unit EXIT 2
  OUTPUT "bus load 136.4 % exceeds max_bus_load 60.0 %.*7407 frames/s fit.*or use CAN FD"
  COMMAND $<TARGET_FILE:daq_bridge> --config ${here}/overload.ini --check-config)
pea_expect_test(bridge_fd_carries_overload LABELS unit EXIT 0
  OUTPUT "configuration ok: CAN FD, bus load 56.6 % of 1000000/5000000 bit/s"
  COMMAND $<TARGET_FILE:daq_bridge> --config ${here}/overload.ini
          --config ${PROJECT_SOURCE_DIR}/config/can/bridge_fd.ini --check-config)

# vcan: one scenario (one VM boot), several checks of what it recorded.
math(EXPR vcan_port "${PEA_TEST_PORT_BASE} + 101")

# DBC mappings ([dbc], daq_bridge/dbc_map.py): pea.dbc mapped gives the built-in table;
# the foreign DBCs resolve; each refusal names the INI line and the DBC's names.
set(dbcs ${here}/dbc)
add_test(NAME bridge_pea_dbc_is_a_mapping COMMAND ${PEA_PYTHON} ${here}/check_mapping.py $<TARGET_FILE:daq_bridge>
  ${PROJECT_SOURCE_DIR}/config/can/bridge.ini ${PROJECT_SOURCE_DIR}/config/can/pea_mapped.ini)
set_tests_properties(bridge_pea_dbc_is_a_mapping PROPERTIES LABELS unit)
# dbc_test(NAME EXIT MAPPING OPTION OUTPUT): daq_bridge on bridge.ini + dbc/MAPPING.ini.
function(dbc_test name exit mapping option output)
  pea_expect_test(${name} LABELS unit EXIT ${exit} OUTPUT "${output}"
    COMMAND $<TARGET_FILE:daq_bridge> --config ${PROJECT_SOURCE_DIR}/config/can/bridge.ini
            --config ${dbcs}/${mapping}.ini ${option})
endfunction()
dbc_test(bridge_dbc_motorola_12bit 0 motorola_12bit --print-config
  "AO_CMD 0x500 classic 4 bytes.*AO_CMD.AO1 +7.12 Motorola unsigned scale 0.03663003663 offset 0 .0.150.*AI_DATA.Position +7.16 Motorola unsigned scale 1e-08 offset -0.0001")
dbc_test(bridge_dbc_fd_mux_29bit 0 fd_mux_29bit --print-config
  "AO_CMD 0x18FF1000 .29-bit. CAN FD 8 bytes.*AO_CMD.Channel +0.8 +Intel +page 1.*AI_DATA 0x18FF2000 .29-bit. CAN FD 16 bytes.*AI_DATA.Channel +0.8 +Intel +page 3.*AMP_FB 0x18FF3000 .29-bit. CAN FD 12 bytes at 20 Hz")
dbc_test(bridge_dbc_intel_offset 0 intel_offset --print-config
  "DAC_OUT.Ch1 +0.16 Intel +unsigned scale 0.005 offset -24 .-24.303.675.*ADC_IN.Ain1 +0.12 Intel +unsigned scale 1e-07 offset -5e-05")
dbc_test(bridge_dbc_refuses_missing_signal 2 refuse_missing --check-config
  "refuse_missing.ini:4: .dbc. setpoint = AO_CMD.AO3: message AO_CMD .[^ ]*motorola_12bit.dbc:9. has no signal 'AO3' .it has: AO1, Alive, OutputEnable.")
dbc_test(bridge_dbc_refuses_out_of_range 2 refuse_range --check-config
  "refuse_range.ini:4: .dbc. setpoint = AO_CMD.AO1 .12-bit unsigned, raw 0..4095: 0..100 V, the DBC's range 0..100 V. cannot carry .supervisor. max_V = 150 V")
dbc_test(bridge_dbc_refuses_overlap 2 refuse_overlap --check-config
  "refuse_overlap.ini:5: .dbc. setpoint_counter = AO_CMD.AO1_LO and setpoint = AO_CMD.AO1 .[^ ]*refuse_overlap.ini:4. overlap in AO_CMD: bits 0.8 and 0.16")
dbc_test(bridge_dbc_refuses_mux_without_multiplexer 2 refuse_mux --check-config
  "refuse_mux.ini:5: .dbc. sample = AI_DATA.Position: Position is multiplexed .m1, [^ ]*refused.dbc:15. but message AI_DATA has no multiplexer signal")
pea_expect_test(board_emulator_refuses_missing_signal LABELS unit EXIT 2
  OUTPUT "refuse_missing.ini:4: .dbc. setpoint = AO_CMD.AO3"
  COMMAND $<TARGET_FILE:board_emulator> --config ${PROJECT_SOURCE_DIR}/config/can/bridge.ini
          --config ${dbcs}/refuse_missing.ini --duration-s 1)

# vcan, mapped: the loop, the candump traffic decoded by cantools through each mapping,
# and the watchdog ramp, on three foreign DBCs (one VM boot: vcan_dbc.py).
set(dbc_out ${CMAKE_CURRENT_BINARY_DIR}/vcan_dbc_out)
set(dbc_maps motorola_12bit fd_mux_29bit intel_offset)
set(dbc_args)
foreach(m ${dbc_maps})
  list(APPEND dbc_args --mapping ${m}=${dbcs}/${m}.ini)
endforeach()
set(vcan_dbc ${PEA_PYTHON} ${here}/vcan_dbc.py --build ${PROJECT_BINARY_DIR} --source ${PROJECT_SOURCE_DIR}
  --out ${dbc_out} --tables ${CMAKE_CURRENT_BINARY_DIR}/vcan_dbc_tables
  --lcm-url "udpm://239.255.76.67:${vcan_port}?ttl=0" ${dbc_args})
add_test(NAME vcan_dbc_tables COMMAND ${vcan_dbc} --resolve)
set_tests_properties(vcan_dbc_tables PROPERTIES LABELS vcan FIXTURES_SETUP vcan_dbc_tables)
add_test(NAME vcan_dbc_run COMMAND ${CMAKE_COMMAND} -E env PEA_VCAN_OUT=${dbc_out}
  ${here}/run_scenario.sh ${PEA_RUN_IN_VCAN} ${vcan_dbc})
set_tests_properties(vcan_dbc_run PROPERTIES LABELS vcan SKIP_RETURN_CODE 77 TIMEOUT 600
  FIXTURES_SETUP vcan_dbc FIXTURES_REQUIRED vcan_dbc_tables RUN_SERIAL TRUE)
foreach(m ${dbc_maps})
  add_test(NAME vcan_dbc_${m} COMMAND ${py} ${here}/check_vcan_dbc.py --out ${dbc_out}/${m} --ini ${dbcs}/${m}.ini
    --bridge-ini ${PROJECT_SOURCE_DIR}/config/can/bridge.ini --bridge-ini ${here}/vcan_bridge.ini
    --bridge-ini ${here}/vcan_dbc.ini)
  set_tests_properties(vcan_dbc_${m} PROPERTIES LABELS vcan SKIP_RETURN_CODE 77 FIXTURES_REQUIRED vcan_dbc)
endforeach()

set(out ${CMAKE_CURRENT_BINARY_DIR}/vcan_out)
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
add_test(NAME vcan_bridge_scenario COMMAND ${CMAKE_COMMAND} -E env PEA_VCAN_OUT=${out}
  ${here}/run_scenario.sh ${PEA_RUN_IN_VCAN} ${PEA_PYTHON} ${here}/vcan_scenario.py
  --build ${PROJECT_BINARY_DIR} --source ${PROJECT_SOURCE_DIR} --out ${out}
  --lcm-url "udpm://239.255.76.67:${vcan_port}?ttl=0" --python-path ${PROJECT_BINARY_DIR}/python)
# RUN_SERIAL: the emulated boards keep real time inside a TCG VM only when nothing
# else competes for the two cores.
set_tests_properties(vcan_bridge_scenario PROPERTIES LABELS "vcan;setup" SKIP_RETURN_CODE 77 TIMEOUT 600
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR} FIXTURES_SETUP vcan_bridge_run RUN_SERIAL TRUE)
set(check ${py} ${here}/check_vcan.py --out ${out} --dbc ${PROJECT_SOURCE_DIR}/config/can/pea.dbc
  --fd-dbc ${PROJECT_SOURCE_DIR}/config/can/pea_fd.dbc
  --bridge-ini ${PROJECT_SOURCE_DIR}/config/can/bridge.ini --bridge-ini ${here}/vcan_bridge.ini)
# Slack for the watchdog timing: the TCG VM stalls processes for up to ~0.3 s.
# classic: the short classic-CAN stage; the rest runs in CAN FD. auth, bridge_kill, second: the
# bridge's part of the fault tests (docs/faults.md). params: ./hil param against the armed bridge.
foreach(c loop candump watchdog limits inject classic auth bridge_kill second params)
  add_test(NAME vcan_bridge_${c} COMMAND ${check} ${c} --slack-s 1.0)
  set_tests_properties(vcan_bridge_${c} PROPERTIES LABELS vcan SKIP_RETURN_CODE 77
    FIXTURES_REQUIRED vcan_bridge_run)
endforeach()

# CANopen CiA 401: the bridge as master, board_emulator as device.
add_subdirectory(canopen)
