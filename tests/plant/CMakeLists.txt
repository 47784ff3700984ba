# plant_sim's own tests: cmocka against closed forms (unit) and the node in real time
# over udpm (integration). Ports PEA_TEST_PORT_BASE + 51..53 (the plant's range: 50-59).
function(plant_unit_test name)
  add_executable(${name} ${name}.c)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE pea_plant ${ARGN} PkgConfig::CMOCKA ${MATH_LIBRARY})
  pea_warnings(${name})
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS unit TIMEOUT 120)
endfunction()

pea_unit_test(test_plant SOURCES test_plant.c LIBS pea_plant)
plant_unit_test(test_plant_analytic)
plant_unit_test(test_plant_model)
plant_unit_test(test_plant_bouc_wen)
plant_unit_test(test_plant_tolerance pea_control)
# mechanics = exact against mechanics = cvode; reads the presets of config/actuators.
plant_unit_test(test_plant_exact pea_control)
target_compile_definitions(test_plant_exact PRIVATE PEA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The integrator chosen at create: CVodeCreate wrapped at link time and counted.
plant_unit_test(test_plant_integrators)
target_link_options(test_plant_integrators PRIVATE -Wl,--wrap=CVodeCreate)

# The MPI plant (the P-611.1S preset) against docs/models.md's MPI evaluated in numpy, both
# mechanics; and the preset's [mpi] weights re-derived (derive_p611_mpi.py).
add_executable(plant_trace plant_trace.c)
target_link_libraries(plant_trace PRIVATE pea_plant ${MATH_LIBRARY})
pea_warnings(plant_trace)
foreach(mechanics exact cvode)
  add_test(NAME plant_mpi_${mechanics} COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/check_mpi.py
    --trace $<TARGET_FILE:plant_trace> --preset ${PROJECT_SOURCE_DIR}/config/actuators/p611_1s.ini
    --mechanics ${mechanics})
  set_tests_properties(plant_mpi_${mechanics} PROPERTIES LABELS unit TIMEOUT 120)
endforeach()
add_test(NAME plant_p611_mpi_preset COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/derive_p611_mpi.py
  --identify $<TARGET_FILE:pea_identify> --preset ${PROJECT_SOURCE_DIR}/config/actuators/p611_1s.ini --check)
set_tests_properties(plant_p611_mpi_preset PROPERTIES LABELS unit TIMEOUT 120)

# Real time (1 kHz, 1 s, with the controller) and the command timeout (controller
# killed mid-run), watched over udpm.
set(py env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON})
set(offset 51)
foreach(case run hold zero)
  math(EXPR port "${PEA_TEST_PORT_BASE} + ${offset}")
  add_test(NAME plant_realtime_${case} COMMAND ${py} ${CMAKE_CURRENT_SOURCE_DIR}/check_realtime.py
    --build ${PROJECT_BINARY_DIR} --config ${CMAKE_CURRENT_SOURCE_DIR}/rt_1khz.ini
    --lcm-url "udpm://239.255.76.67:${port}?ttl=0" --case ${case})
  set_tests_properties(plant_realtime_${case} PROPERTIES LABELS integration TIMEOUT 90)
  math(EXPR offset "${offset} + 1")
endforeach()

# Command line: the new options are documented and checked; --print-config reads back.
add_test(NAME plant_cli_help_documents_options COMMAND sh -c
  "$<TARGET_FILE:plant_sim> --help | grep -q -- '--mode MODE' && $<TARGET_FILE:plant_sim> --help | grep -q -- '--on-command-timeout' && $<TARGET_FILE:plant_sim> --help | grep -q -- '--rt-priority' && $<TARGET_FILE:plant_sim> --help | grep -q -- '--mlockall' && $<TARGET_FILE:plant_sim> --help | grep -q -- '--command-timeout-s' && $<TARGET_FILE:plant_sim> --help | grep -q 'absolute_tolerance_m'")
pea_expect_test(plant_cli_bad_mode EXIT 2 OUTPUT "--mode fast: \\[run\\] mode: 'fast' is not one of: lockstep realtime"
  COMMAND $<TARGET_FILE:plant_sim> --mode fast)
pea_expect_test(plant_cli_bad_priority EXIT 2 OUTPUT "--rt-priority 100: \\[run\\] realtime_priority: 100 is out of range: must be in \\[0, 99\\]"
  COMMAND $<TARGET_FILE:plant_sim> --rt-priority 100)
set(printed ${CMAKE_CURRENT_BINARY_DIR}/printed.ini)
add_test(NAME plant_print_config_reads_back COMMAND bash -c
  "$<TARGET_FILE:plant_sim> --print-config --mode realtime --on-command-timeout hold > ${printed} && cmp ${printed} <($<TARGET_FILE:plant_sim> --config ${printed} --print-config)")
set_tests_properties(plant_cli_help_documents_options plant_cli_bad_mode plant_cli_bad_priority
  plant_print_config_reads_back PROPERTIES LABELS integration)

# Timing-sensitive (real-time pacing, kill -9 timing): run alone, not beside other tests.
set_tests_properties(plant_realtime_run plant_realtime_hold plant_realtime_zero PROPERTIES RUN_SERIAL TRUE)

# The walking piezo stepper of seed 003 (plant_sim/stepper.h): closed-form step length,
# reversal, standstill, phases A-D, energy balance, FAST against the event-located CVODE.
plant_unit_test(test_stepper)
target_compile_definitions(test_stepper PRIVATE PEA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_options(test_stepper PRIVATE -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc) # counted around stepper_step
# The preset waveform table is docs/models.md's shape evaluated in numpy (test_stepper checks
# that the C preset equals the file).
add_test(NAME plant_stepper_waveforms_csv COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/stepper_waveforms.py
  --check ${PROJECT_SOURCE_DIR}/config/stepper/seed003_waveforms.csv)
set_tests_properties(plant_stepper_waveforms_csv PROPERTIES LABELS unit)
