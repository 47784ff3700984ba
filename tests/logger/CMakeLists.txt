# The logger's own tests. Unit: the write queue and the file writer (cmocka).
# Integration: the node over real udpm (ports below), checked with the stock Python
# lcm.EventLog and lcm-logplayer.
foreach(name test_write_queue test_log_file)
  add_executable(${name} ${name}.c)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE pea_logger PkgConfig::CMOCKA ${MATH_LIBRARY})
  pea_warnings(${name})
  add_test(NAME logger_${name} COMMAND ${name})
  set_tests_properties(logger_${name} PROPERTIES LABELS unit TIMEOUT 60)
endforeach()

pea_unit_test(test_streams SOURCES test_streams.c LIBS pea_logger)

set(out ${CMAKE_CURRENT_BINARY_DIR}/out)
file(MAKE_DIRECTORY ${out})
set(py env PYTHONPATH=${PROJECT_BINARY_DIR}/python:${CMAKE_CURRENT_SOURCE_DIR} ${PEA_PYTHON})
set(here ${CMAKE_CURRENT_SOURCE_DIR})
get_filename_component(lcm_prefix "${lcm_DIR}/../../.." ABSOLUTE)
set(logplayer ${lcm_prefix}/bin/lcm-logplayer)
# The logger's multicast ports: PEA_TEST_PORT_BASE + 11..16, inside the 1..19 given to
# this component and clear of tests/integration's 1..4 in the same build tree.
function(logger_port offset var)
  math(EXPR p "${PEA_TEST_PORT_BASE} + ${offset}")
  set(${var} ${p} PARENT_SCOPE)
endfunction()
logger_port(11 port_gaps)
logger_port(12 port_kill)
logger_port(13 port_kill_player)
logger_port(14 port_full)
logger_port(15 port_replay)
logger_port(16 port_rmem)

# A synthetic run with known seqs left out; its log feeds the replay and export tests.
add_test(NAME logger_counts_injected_seq_gaps COMMAND ${py} ${here}/check_gaps.py
  --build ${PROJECT_BINARY_DIR} --log ${out}/gaps.lcmlog --port ${port_gaps})
set_tests_properties(logger_counts_injected_seq_gaps PROPERTIES FIXTURES_SETUP logger_gaps_log
  LABELS integration TIMEOUT 60)
# lcm-logplayer replays it into a second logger: identical payloads per channel.
add_test(NAME logger_replay_gives_identical_payloads COMMAND ${py}
  ${PROJECT_SOURCE_DIR}/tests/integration/check_replay.py --build ${PROJECT_BINARY_DIR}
  --logplayer ${logplayer} --log ${out}/gaps.lcmlog --out ${out} --port ${port_replay} --logger-exit 6)
add_test(NAME logger_export_csv_round_trip COMMAND ${py} ${here}/check_export.py
  --python ${PEA_PYTHON} --tool ${PROJECT_SOURCE_DIR}/tools/export_log.py --log ${out}/gaps.lcmlog --out ${out})
set_tests_properties(logger_replay_gives_identical_payloads logger_export_csv_round_trip PROPERTIES
  FIXTURES_REQUIRED logger_gaps_log LABELS integration TIMEOUT 60)

add_test(NAME logger_kill9_log_reads_cleanly COMMAND ${py} ${here}/check_kill9.py
  --build ${PROJECT_BINARY_DIR} --logplayer ${logplayer} --out ${out} --port ${port_kill}
  --player-port ${port_kill_player})
set_tests_properties(logger_kill9_log_reads_cleanly PROPERTIES LABELS integration TIMEOUT 60)

# Mounts a 256 KiB tmpfs: needs root; exit 77 (skipped, with the reason) otherwise.
add_test(NAME logger_disk_full_keeps_file_valid COMMAND ${py} ${here}/check_disk_full.py
  --build ${PROJECT_BINARY_DIR} --port ${port_full})
set_tests_properties(logger_disk_full_keeps_file_valid PROPERTIES LABELS integration TIMEOUT 60
  SKIP_RETURN_CODE 77)

# The rmem_max warning: ask for more than any default cap (1 GiB), stop after 1 s.
# Without CAP_NET_ADMIN (root gets the buffer past the cap: no warning there): root
# drops it from its bounding set rather than becoming another user, who may not be
# able to reach a build in a private folder (a clone under mktemp -d).
pea_expect_test(logger_warns_when_rmem_max_is_small LABELS integration TIMEOUT 30 EXIT 0
  OUTPUT "recv_buffer_capped: socket receive buffer 1073741824 bytes requested, the kernel granted [0-9]+ bytes \\(net.core.rmem_max\\)"
  COMMAND sh -c "d=$(mktemp -d) && if [ $(id -u) -eq 0 ]; then as='setpriv --bounding-set=-net_admin --inh-caps=-net_admin'; else as=''; fi && timeout --preserve-status -s INT 1 $as $<TARGET_FILE:logger> -o $d/rmem.lcmlog --recv-buffer-bytes 1073741824 --lcm-url udpm://239.255.76.67:${port_rmem}?ttl=0; r=$?; rm -rf $d; exit $r")
pea_expect_test(logger_help_lists_options LABELS integration EXIT 0
  OUTPUT "--flush-interval-s.*--max-file-mb.*--on-disk-full.*--queue-mb.*--recv-buffer-bytes.*--git-revision"
  COMMAND $<TARGET_FILE:logger> --help)

# Timing-sensitive (kill -9 timing, a replay at recorded speed): run alone.
set_tests_properties(logger_kill9_log_reads_cleanly logger_replay_gives_identical_payloads PROPERTIES RUN_SERIAL TRUE)

# Rotation and stop signals under traffic, nothing lost (ports PEA_TEST_PORT_BASE +
# 17..19): SIGHUP mid-stream, --max-file-mb, SIGINT/SIGTERM while a fast publisher is
# still sending. Fast publishers and drain timing: run alone.
logger_port(17 port_sighup)
logger_port(18 port_size)
logger_port(19 port_stop)
add_test(NAME logger_sighup_rotation_loses_nothing COMMAND ${py} ${here}/check_rotation.py --case sighup
  --build ${PROJECT_BINARY_DIR} --out ${out} --port ${port_sighup})
add_test(NAME logger_size_rotation_loses_nothing COMMAND ${py} ${here}/check_rotation.py --case size
  --build ${PROJECT_BINARY_DIR} --out ${out} --port ${port_size})
add_test(NAME logger_stop_signals_drain_under_traffic COMMAND ${py} ${here}/check_stop_drain.py
  --build ${PROJECT_BINARY_DIR} --out ${out} --port ${port_stop})
set_tests_properties(logger_sighup_rotation_loses_nothing logger_size_rotation_loses_nothing
  logger_stop_signals_drain_under_traffic PROPERTIES LABELS integration TIMEOUT 90 RUN_SERIAL TRUE)
# An empty output name is a usage error that says so (it was "...: Success", exit 3).
pea_expect_test(logger_refuses_empty_output LABELS integration EXIT 2
  OUTPUT "logger: --output: expected a file name, got an empty string"
  COMMAND $<TARGET_FILE:logger> --output=)
# Two loggers splitting a rig's channels by regex, merged in time order by the export
# (docs/performance.md: growing past one logger host); port PEA_TEST_PORT_BASE + 277.
logger_port(277 port_merge)
pea_expect_test(logger_split_by_regex_merges_in_time_order EXIT 0 OUTPUT "all checks passed" LABELS integration
  TIMEOUT 120 COMMAND ${py} ${here}/check_merge.py --build ${PROJECT_BINARY_DIR} --source ${PROJECT_SOURCE_DIR}
  --python ${PEA_PYTHON} --out ${out} --port ${port_merge})
