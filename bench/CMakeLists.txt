# Benchmarks: they print figures and ratios; they are not timed tests.
add_executable(bench_plant_speed plant_speed.c)
target_link_libraries(bench_plant_speed PRIVATE pea_plant pea_control)
pea_warnings(bench_plant_speed)
