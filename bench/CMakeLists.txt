# Benchmarks: they print figures and ratios; they are not timed tests.
add_executable(bench_plant_speed plant_speed.c)
target_link_libraries(bench_plant_speed PRIVATE pea_plant pea_control)
pea_warnings(bench_plant_speed)

add_executable(bench_loop_latency loop_latency.c)
target_link_libraries(bench_loop_latency PRIVATE pea_lcmtypes lcm)
pea_warnings(bench_loop_latency)

add_executable(bench_rt_jitter rt_jitter.c)
pea_warnings(bench_rt_jitter)

if(TARGET pea_emulator)
  add_executable(bench_bridge_emulator_speed bridge_emulator_speed.c)
  target_link_libraries(bench_bridge_emulator_speed PRIVATE pea_emulator ${MATH_LIBRARY})
  pea_warnings(bench_bridge_emulator_speed)
endif()
