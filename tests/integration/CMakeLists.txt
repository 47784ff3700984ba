# Integration tests: real processes over udpm on loopback, in lockstep. Each test
# has a multicast port of its own, so ctest -j runs them side by side.
set(out ${CMAKE_CURRENT_BINARY_DIR}/out)
file(MAKE_DIRECTORY ${out})
set(py env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON})
set(here ${CMAKE_CURRENT_SOURCE_DIR})
set(run_loop ${PROJECT_SOURCE_DIR}/tools/run_loop.py)
get_filename_component(lcm_prefix "${lcm_DIR}/../../.." ABSOLUTE)
set(logplayer ${lcm_prefix}/bin/lcm-logplayer)
# Ports PEA_TEST_PORT_BASE + 1.. : give two build trees tested at once distinct bases.
set(PEA_TEST_PORT_BASE 7710 CACHE STRING "first multicast port of the integration tests")
macro(port offset)
  math(EXPR test_port "${PEA_TEST_PORT_BASE} + ${offset}")
  set(lcm_url "udpm://239.255.76.67:${test_port}?ttl=0")
endmacro()

# One 2 s closed-loop run (plant_sim, controller, logger) whose log several checks read.
port(1)
add_test(NAME loop_run COMMAND ${PEA_PYTHON} ${run_loop} --build ${PROJECT_BINARY_DIR}
  --log ${out}/loop.lcmlog --duration-s 2 --lcm-url ${lcm_url} --quiet)
set_tests_properties(loop_run PROPERTIES FIXTURES_SETUP loop_log LABELS "integration;setup" TIMEOUT 300)

# Every channel, contiguous samples, no seq gaps; max error after the first period
# within 1 um, 0.5 % of the 200 um range (the demo measures ~0.45 um).
add_test(NAME loop_log_complete COMMAND ${py} ${here}/check_log.py ${out}/loop.lcmlog
  --max-error-um 1.0 --settle-s 1.0 --samples 20000)
add_test(NAME loop_metrics_match_numpy COMMAND ${py} ${here}/check_metrics.py
  --metrics $<TARGET_FILE:pea_metrics> --log ${out}/loop.lcmlog)
# Logs written before the types gained auth fields still read (lcmtypes/legacy).
add_test(NAME old_logs_still_read COMMAND ${py} ${here}/check_old_log.py --log ${out}/old_types.lcmlog)
set_tests_properties(old_logs_still_read PROPERTIES LABELS integration)
port(2)
add_test(NAME loop_log_replays_with_lcm_logplayer COMMAND ${py} ${here}/check_replay.py
  --build ${PROJECT_BINARY_DIR} --logplayer ${logplayer} --log ${out}/loop.lcmlog --out ${out} --port ${test_port})
add_test(NAME loop_plot_written COMMAND ${CMAKE_COMMAND}
  -DPY=${PEA_PYTHON} -DPYTHONPATH=${PROJECT_BINARY_DIR}/python -DSCRIPT=${PROJECT_SOURCE_DIR}/tools/plot_run.py
  -DLOG=${out}/loop.lcmlog -DPNG=${out}/loop.png -P ${here}/check_plot.cmake)
# Bouc-Wen parameters identified from the logged run match the simulated ones.
add_test(NAME identify_bouc_wen_from_loop_log COMMAND ${py} ${here}/check_identify.py
  --identify $<TARGET_FILE:pea_identify> --log ${out}/loop.lcmlog --out ${out})
# Empty, random-bytes, missing and torn copies of that log: identification, export and
# plot give one-line messages and defined exit codes (a torn log: a warning, then its
# events before the tear).
add_test(NAME identify_export_plot_bad_logs COMMAND ${py} ${here}/check_bad_logs.py
  --identify $<TARGET_FILE:pea_identify> --log ${out}/loop.lcmlog --out ${out})
set_tests_properties(loop_log_complete loop_metrics_match_numpy loop_log_replays_with_lcm_logplayer
  loop_plot_written identify_bouc_wen_from_loop_log identify_export_plot_bad_logs
  PROPERTIES FIXTURES_REQUIRED loop_log LABELS integration TIMEOUT 300)

port(3)
set(port_a ${test_port})
port(4)
add_test(NAME lockstep_is_deterministic COMMAND ${py} ${here}/check_determinism.py
  --build ${PROJECT_BINARY_DIR} --out ${out} --ports ${port_a} ${test_port})
set_tests_properties(lockstep_is_deterministic PROPERTIES LABELS integration TIMEOUT 300)
# N channels end to end: two 3-channel runs identical, channel 0 = the single-channel run
# bit for bit, every channel's reference and tracking, the EventLog's channels, and a
# controller of another channel count refused (channels_mismatch).
port(11)
set(port_a ${test_port})
port(12)
set(port_b ${test_port})
port(13)
set(port_c ${test_port})
port(14)
add_test(NAME lockstep_channels_end_to_end COMMAND ${py} ${here}/check_channels.py
  --build ${PROJECT_BINARY_DIR} --out ${out} --ports ${port_a} ${port_b} ${port_c} ${test_port} --channels 3)
set_tests_properties(lockstep_channels_end_to_end PROPERTIES LABELS integration TIMEOUT 300)

# Command-line behaviour a user meets first: help, bad values, bad files.
# cli_test(name exit_code regex command...): the exit code and the message, both.
function(cli_test name code regex)
  pea_expect_test(${name} EXIT ${code} OUTPUT "${regex}" COMMAND ${ARGN} LABELS integration)
endfunction()
cli_test(cli_plant_help 0 "Usage: plant_sim" $<TARGET_FILE:plant_sim> --help)
cli_test(cli_controller_help 0 "Usage: controller" $<TARGET_FILE:controller> --help)
cli_test(cli_logger_help 0 "Usage: logger" $<TARGET_FILE:logger> --help)
cli_test(cli_plant_bad_duration 2 "--duration-s -1: \\[run\\] duration_s: -1 is out of range"
  $<TARGET_FILE:plant_sim> --duration-s -1)
cli_test(cli_controller_bad_busy_poll 2 "--busy-poll-us: expected microseconds 0..10000000, got '-5'"
  $<TARGET_FILE:controller> --busy-poll-us -5)
cli_test(cli_controller_bad_cpu 2 "--cpu: expected a list of cores like 0 or 0,2 or 1-3, got '0,'"
  $<TARGET_FILE:controller> --cpu 0,)
cli_test(cli_plant_unknown_key 2 "unknown key 'mas_kg'"
  $<TARGET_FILE:plant_sim> --config ${here}/bad_key.ini)
cli_test(cli_plant_invalid_value 2 "bad_value.ini:[0-9]+: invalid plant configuration: \\[dynamics\\]"
  $<TARGET_FILE:plant_sim> --config ${here}/bad_value.ini)
cli_test(cli_logger_unwritable 3 "logger: cannot (create|open)"
  $<TARGET_FILE:logger> -o /proc/no/such/dir/x.lcmlog)
cli_test(cli_plant_bad_channels 2 "bad_channels.ini:3: \\[plant\\] channels: 9 is out of range: must be in \\[1, 8\\]"
  $<TARGET_FILE:plant_sim> --config ${here}/bad_channels.ini)
cli_test(cli_controller_bad_channels 2 "bad_channels.ini:6: \\[controller\\] channels: 0 is out of range: must be in \\[1, 8\\]"
  $<TARGET_FILE:controller> --config ${here}/bad_channels.ini)
include(${here}/cli_input.cmake)
# --cpu pins the running node (the kernel's own view of it, /proc/PID/status).
port(6)
add_test(NAME cli_cpu_pins_the_node COMMAND sh -c
  "$<TARGET_FILE:controller> --cpu 0 --lcm-url '${lcm_url}' >/dev/null & p=$!; sleep 0.5; \
   grep Cpus_allowed_list /proc/$p/status; grep -q 'Cpus_allowed_list:[[:space:]]*0$' /proc/$p/status; r=$?; \
   kill $p; wait $p; exit $r")
set_tests_properties(cli_cpu_pins_the_node PROPERTIES LABELS integration)
# The exit codes too, not only the messages.
add_test(NAME cli_exit_codes COMMAND sh -c
  "$<TARGET_FILE:plant_sim> --duration-s -1 2>/dev/null; test $? -eq 2 && $<TARGET_FILE:controller> --bogus 2>/dev/null; test $? -eq 2")
set_tests_properties(cli_exit_codes PROPERTIES LABELS integration)

# The types jar lcm-spy loads holds every message class.
if(PEA_TYPES_JAR)
  add_test(NAME types_jar_has_every_type COMMAND ${CMAKE_COMMAND} -DJAR=${Java_JAR_EXECUTABLE}
    -DFILE=${PEA_TYPES_JAR} "-DTYPES=${PEA_LCM_TYPES}" -P ${here}/check_jar.cmake)
  set_tests_properties(types_jar_has_every_type PROPERTIES LABELS integration)
endif()

# The preset and demo experiment files describe exactly the embedded default.
add_test(NAME presets_equal_embedded_default COMMAND bash -c
  "cmp <($<TARGET_FILE:plant_sim> --print-config) <($<TARGET_FILE:plant_sim> --config ${PROJECT_SOURCE_DIR}/config/actuators/apa230l.ini --config ${PROJECT_SOURCE_DIR}/config/experiments/seed000_pi_demo.ini --print-config)")
set_tests_properties(presets_equal_embedded_default PROPERTIES LABELS integration)

# ./hil doctor on this machine: every check runs and none fails (warnings allowed).
pea_expect_test(doctor_reports_no_failure LABELS integration EXIT 0
  COMMAND ${py} ${PROJECT_SOURCE_DIR}/tools/doctor.py
  OUTPUT "multicast route.*socket receive buffer.*CAN.*clock source.*real-time scheduling.*machine stalls.*[0-9]+ ok, [0-9]+ warnings, 0 failures")

# cmake --install and find_package(pea_hil) from a downstream project.
pea_expect_test(install_and_find_package LABELS integration TIMEOUT 300 EXIT 0
  OUTPUT "consumer: ok\nUsage: plant_sim"
  COMMAND ${PROJECT_SOURCE_DIR}/tests/consumer/install_and_consume.sh ${PROJECT_BINARY_DIR} ${lcm_DIR})

# The lockstep loop keeps pace with a logger frozen for 0.5 s mid-run: nothing lost.
port(5)
add_test(NAME loop_waits_for_a_frozen_logger COMMAND ${py} ${here}/check_logger_pace.py
  --build ${PROJECT_BINARY_DIR} --log ${out}/pace.lcmlog --port ${test_port} --duration-s 10 --pause-s 0.5)
set_tests_properties(loop_waits_for_a_frozen_logger PROPERTIES LABELS integration TIMEOUT 900)

# A replay at recorded speed must not compete with other tests for the cores.
set_tests_properties(loop_log_replays_with_lcm_logplayer PROPERTIES RUN_SERIAL TRUE)

# Inputs that gave a wrong result with exit 0 now fail the run in one line: a period
# mismatch, a reference beyond reach or below the remanence, a feedforward amplification that disagrees
# (check_failed_runs.py). Ports PEA_TEST_PORT_BASE + 195..198.
set(failed_port 195)
foreach(case period reach remanence amplification)
  math(EXPR port "${PEA_TEST_PORT_BASE} + ${failed_port}")
  math(EXPR failed_port "${failed_port} + 1")
  add_test(NAME failed_run_${case} COMMAND ${py} ${here}/check_failed_runs.py ${case} --build ${PROJECT_BINARY_DIR}
    --log ${out}/failed_${case}.lcmlog --port ${port})
  set_tests_properties(failed_run_${case} PROPERTIES LABELS integration TIMEOUT 120)
endforeach()
