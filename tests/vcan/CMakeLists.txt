# Tests that need a (virtual) CAN interface. Each runs through run_in_vcan.sh,
# which gives the command a vcan0 (netns if the host kernel has vcan, else a
# qemu TCG VM) and exits 77 when neither is possible: ctest reports SKIP.
# Run only these: ctest -L vcan

set(PEA_RUN_IN_VCAN "${CMAKE_CURRENT_SOURCE_DIR}/run_in_vcan.sh"
    CACHE INTERNAL "Runs a command where vcan0 exists (tests/vcan/run_in_vcan.sh)")

# pea_add_vcan_test(<name> <command> [args...])
# Registers <command> to run inside run_in_vcan.sh with the vcan label, the
# skip code and a timeout that leaves room for a first run that downloads the
# VM kernel and for a slow TCG VM (the VM itself is killed after
# PEA_VCAN_TIMEOUT, default 300 s). CMake functions are global, so CAN-bridge
# tests in directories added after tests/vcan can use it too.
function(pea_add_vcan_test name)
  add_test(NAME ${name} COMMAND "${PEA_RUN_IN_VCAN}" ${ARGN})
  set_tests_properties(${name} PROPERTIES LABELS vcan SKIP_RETURN_CODE 77 TIMEOUT 600)
endfunction()

# The environment itself: vcan0 is up and a frame goes through it intact.
pea_add_vcan_test(vcan_smoke "${CMAKE_CURRENT_SOURCE_DIR}/smoke_test.sh")

# The runner's contract (exit code, stdout/stderr, args, env, cwd). It calls
# run_in_vcan.sh itself, so it is not wrapped.
add_test(NAME vcan_runner_contract COMMAND "${CMAKE_CURRENT_SOURCE_DIR}/runner_contract_test.sh")
set_tests_properties(vcan_runner_contract PROPERTIES LABELS vcan SKIP_RETURN_CODE 77 TIMEOUT 600)
