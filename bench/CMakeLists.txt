# Benchmarks: they print figures and ratios; they are not timed tests.
find_package(Threads REQUIRED)
add_executable(bench_plant_speed plant_speed.c)
target_link_libraries(bench_plant_speed PRIVATE pea_plant pea_control)
target_include_directories(bench_plant_speed PRIVATE ${PROJECT_SOURCE_DIR}/tests/plant)
pea_warnings(bench_plant_speed)
# plant_sim + controller + logger over LCM in lockstep (spawns all three): bench_plant_lockstep [PORT]
add_executable(bench_plant_lockstep plant_lockstep.c)
target_compile_definitions(bench_plant_lockstep PRIVATE
  PLANT_SIM="$<TARGET_FILE:plant_sim>" CONTROLLER="$<TARGET_FILE:controller>" LOGGER="$<TARGET_FILE:logger>")
target_link_libraries(bench_plant_lockstep PRIVATE pea_plant pea_control pea_lcmtypes)
add_dependencies(bench_plant_lockstep plant_sim controller logger)
pea_warnings(bench_plant_lockstep)

# Loop round trip against the raw UDP floor: bench_loop_latency CONTROLLER [SAMPLES] [PORT_BASE]
add_executable(bench_loop_latency loop_latency.c)
target_link_libraries(bench_loop_latency PRIVATE pea_node)
pea_warnings(bench_loop_latency)

# Deadline misses, plain clock_nanosleep against pea_wait_until: bench_rt_jitter [SECONDS] [SPIN_US,...]
add_executable(bench_rt_jitter rt_jitter.c)
target_link_libraries(bench_rt_jitter PRIVATE pea_util Threads::Threads)
pea_warnings(bench_rt_jitter)

if(TARGET pea_emulator)
  add_executable(bench_bridge_emulator_speed bridge_emulator_speed.c)
  target_link_libraries(bench_bridge_emulator_speed PRIVATE pea_emulator ${MATH_LIBRARY})
  pea_warnings(bench_bridge_emulator_speed)
endif()

# daq_bridge frames/s and CAN -> LCM latency against candump on vcan, one VM boot, the
# same injected frames, for pea.dbc, a mapped DBC and CANopen (bench/bridge_vcan.py; needs
# daq_bridge, board_emulator and these two: a bare CAN -> datagram relay, the floor, and
# a sink that timestamps what arrives):
#   .venv/bin/python bench/bridge_vcan.py --build BUILD
foreach(b relay sink)
  add_executable(bench_bridge_${b} bridge_${b}.c)
  pea_warnings(bench_bridge_${b})
endforeach()

# Logger throughput: ours against lcm-logger, in one run (bench/logger_rate.py):
#   PYTHONPATH=BUILD/python .venv/bin/python bench/logger_rate.py --build BUILD
add_executable(bench_logger_publisher logger_publisher.c)
target_link_libraries(bench_logger_publisher PRIVATE pea_lcmtypes lcm)
pea_warnings(bench_logger_publisher)

# Control step times (MPC (6,1) median, (20,5) p99, PID, feedforward): bench_controller_step
add_executable(bench_controller_step controller_step.c)
target_link_libraries(bench_controller_step PRIVATE pea_control)
pea_warnings(bench_controller_step)

# Command authentication per message: encode, encode+sign, verify, check, reject,
# and their ratio to the plain encode: bench_auth_overhead [batches]
add_executable(bench_auth_overhead auth_overhead.c)
target_link_libraries(bench_auth_overhead PRIVATE pea_node)
pea_warnings(bench_auth_overhead)

# The two MPC variants of seed 004 (docs/papers.md) on the CVODE plant, in-process (tools/narx_compare.py
# runs it): bench_narx_mpc --plant INI --narx WEIGHTS [--arx PARAMS] ...
add_executable(bench_narx_mpc narx_mpc.c)
target_link_libraries(bench_narx_mpc PRIVATE pea_plant pea_control)
pea_warnings(bench_narx_mpc)

# The plant as an FMU (fmi/fmu_import, plant_sim's [fmu] file) beside the built-in
# plant_t, in-process, same run: bench_fmu_plant PLANT.fmu ACTUATOR.ini (bench/fmu_plant.py
# exports the FMU with tools/fmu.py first).
add_executable(bench_fmu_plant fmu_plant.c)
target_link_libraries(bench_fmu_plant PRIVATE pea_fmu_import pea_plant pea_control)
pea_warnings(bench_fmu_plant)

# The MPC over seed 004's LSTM NARX network (controller/mpc_lstm): step time against the
# 1 ms sample period, Np 6 with Nc 1 and 3, for seed 004's network size and smaller ones.
add_executable(bench_lstm_mpc lstm_mpc.c)
target_link_libraries(bench_lstm_mpc PRIVATE pea_plant pea_control)
pea_warnings(bench_lstm_mpc)
