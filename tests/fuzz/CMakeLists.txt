# libFuzzer targets (clang, -DPEA_FUZZ=ON; tests/fuzz/run_fuzz.sh builds and runs
# them). Every LCM decode path of the nodes, the logger's seq reader, the config
# parser, the event-log reader, the CAN bridge's frame handling and the MAC check. Seed corpora: tests/fuzz/corpus/<target>/.
function(pea_fuzz_target name)
  add_executable(${name} ${name}.c)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endfunction()
pea_fuzz_target(fuzz_lcm_decode pea_lcmtypes)
pea_fuzz_target(fuzz_streams pea_logger)
pea_fuzz_target(fuzz_ini pea_util)
pea_fuzz_target(fuzz_eventlog lcm)
pea_fuzz_target(fuzz_can_frames pea_bridge)
pea_fuzz_target(fuzz_auth pea_node pea_lcmtypes)
