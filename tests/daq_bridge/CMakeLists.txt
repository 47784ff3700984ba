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
# classic: the short classic-CAN stage; the rest runs in CAN FD. auth, bridge_kill: the
# bridge's part of the fault tests (docs/faults.md).
foreach(c loop candump watchdog limits inject classic auth bridge_kill)
  add_test(NAME vcan_bridge_${c} COMMAND ${check} ${c} --slack-s 1.0)
  set_tests_properties(vcan_bridge_${c} PROPERTIES LABELS vcan SKIP_RETURN_CODE 77
    FIXTURES_REQUIRED vcan_bridge_run)
endforeach()
