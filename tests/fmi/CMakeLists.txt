# The plant as an FMU (fmi/, tools/fmu.py), label fmi: fmpy validates and simulates the
# exported FMU, and its outputs equal PEA_TRUTH of plant_sim's own lockstep runs (real
# processes, tools/run_loop.py) on the same preset, sample by sample.
set(out ${CMAKE_CURRENT_BINARY_DIR}/out)
file(MAKE_DIRECTORY ${out})
set(here ${CMAKE_CURRENT_SOURCE_DIR})
set(py env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON})
set(fmu_tool ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/fmu.py --build ${PROJECT_BINARY_DIR})
set(actuators ${PROJECT_SOURCE_DIR}/config/actuators)
set(experiments ${PROJECT_SOURCE_DIR}/config/experiments)

# Two cases: seed 000's APA230L (Bouc-Wen, exact mechanics) on the demo's PI sine, and
# seed 001's P-611.1S (MPI) integrated by CVODE on its PID run.
set(apa_ini ${actuators}/apa230l.ini)
set(apa_configs --config ${apa_ini} --config ${experiments}/seed000_pi_demo.ini)
configure_file(${actuators}/p611_1s.ini ${out}/p611_cvode.ini COPYONLY)
file(READ ${here}/cvode.ini cvode_text)
file(APPEND ${out}/p611_cvode.ini "\n${cvode_text}")
set(p611_ini ${out}/p611_cvode.ini)
set(p611_configs --config ${p611_ini} --config ${experiments}/seed001_low_gain_pid.ini)

math(EXPR port_a "${PEA_TEST_PORT_BASE} + 270")
math(EXPR port_b "${PEA_TEST_PORT_BASE} + 271")
foreach(case apa p611)
  add_test(NAME fmi_export_${case} COMMAND ${fmu_tool} ${${case}_ini} ${out}/${case}.fmu)
  set_tests_properties(fmi_export_${case} PROPERTIES FIXTURES_SETUP fmi_${case}_fmu LABELS "fmi;setup")
  if(case STREQUAL apa)
    set(port ${port_a})
  else()
    set(port ${port_b})
  endif()
  add_test(NAME fmi_reference_${case} COMMAND ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/run_loop.py
    --build ${PROJECT_BINARY_DIR} --log ${out}/${case}.lcmlog ${${case}_configs} --duration-s 1
    --lcm-url "udpm://239.255.76.67:${port}?ttl=0" --quiet)
  set_tests_properties(fmi_reference_${case} PROPERTIES FIXTURES_SETUP fmi_${case}_log
    LABELS "fmi;setup" TIMEOUT 300)
  # Measured: 0 on every state (the same plant_t code, the same commands); the
  # tolerances are a rounding's worth.
  add_test(NAME fmi_equals_plant_sim_${case} COMMAND ${py} ${here}/check_fmu_vs_log.py
    --fmu ${out}/${case}.fmu --log ${out}/${case}.lcmlog --min-samples 10000
    --tolerance-m 1e-15 --tolerance-V 1e-12 --tolerance-m-per-s 1e-12)
  set_tests_properties(fmi_equals_plant_sim_${case} PROPERTIES
    FIXTURES_REQUIRED "fmi_${case}_fmu;fmi_${case}_log" LABELS fmi TIMEOUT 300)
endforeach()

# The comparison can fail: the APA230L's FMU against the P-611.1S's run.
pea_expect_test(fmi_other_preset_differs EXIT 1 OUTPUT "FAIL: max \\|FMU - plant_sim\\| position_m"
  COMMAND ${py} ${here}/check_fmu_vs_log.py --fmu ${out}/apa.fmu --log ${out}/p611.lcmlog
  --tolerance-m 1e-15 --tolerance-V 1e-12 --tolerance-m-per-s 1e-12 LABELS fmi)
set_tests_properties(fmi_other_preset_differs PROPERTIES FIXTURES_REQUIRED "fmi_apa_fmu;fmi_p611_log")

add_test(NAME fmi_simulate_fmu COMMAND ${py} ${here}/check_fmu_simulate.py --fmu ${out}/apa.fmu --preset ${apa_ini})
set_tests_properties(fmi_simulate_fmu PROPERTIES FIXTURES_REQUIRED fmi_apa_fmu LABELS fmi)

# Bad input: one line, file:line for a bad key, non-zero exit, no FMU written.
pea_expect_test(fmi_export_missing_preset EXIT 2
  OUTPUT "fmu: no actuator 'nosuch': not a file, and not one of config/actuators/: apa230l"
  COMMAND ${fmu_tool} nosuch ${out}/nosuch.fmu LABELS fmi)
pea_expect_test(fmi_export_unknown_key EXIT 2 OUTPUT "fmu: [^\n]*unknown_key.ini:4: [^\n]*mas_kg"
  COMMAND sh -c "${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/fmu.py --build ${PROJECT_BINARY_DIR} ${here}/unknown_key.ini ${out}/bad.fmu; rc=$?; test ! -e ${out}/bad.fmu || echo 'an FMU was written'; exit $rc"
  LABELS fmi)

# Import (fmi/fmu_import.c): the exported FMU stepped through libzip + expat + dlopen
# equals the built-in plant_t; bad FMUs are refused with their reason.
add_test(NAME fmi_make_bad_fmus COMMAND ${PEA_PYTHON} ${here}/make_bad_fmus.py ${out}/apa.fmu ${out})
set_tests_properties(fmi_make_bad_fmus PROPERTIES FIXTURES_REQUIRED fmi_apa_fmu FIXTURES_SETUP fmi_bad_fmus
  LABELS "fmi;setup")
add_executable(test_fmu_import test_fmu_import.c)
target_include_directories(test_fmu_import PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(test_fmu_import PRIVATE pea_fmu_import pea_plant PkgConfig::CMOCKA ${MATH_LIBRARY})
pea_warnings(test_fmu_import)
add_test(NAME fmi_import COMMAND test_fmu_import ${out} ${apa_ini})
set_tests_properties(fmi_import PROPERTIES FIXTURES_REQUIRED "fmi_apa_fmu;fmi_bad_fmus" LABELS fmi)

# plant_sim on FMUs ([fmu] file, plant_sim/plant_fmu.c). A second-order stage that is
# not ours (tests/fmi/second_order: C sources built by fmpy) under PI over real
# processes: every logged position equals fmpy's own FMU2Slave stepping it with the
# logged commands (exactly: measured 0), and scipy's exact ZOH response of its equation
# to 1e-14 m (measured 4.6e-16 m: its RK4); RMSE after 0.2 s <= 6.5 um (measured 5.76 um,
# the PI's lag on the 5 Hz sine). Then in real time at 1 kHz: run_loop's verdict and
# RMSE <= 7 um (measured 5.75 um); timing-sensitive, so run alone.
math(EXPR port_stage "${PEA_TEST_PORT_BASE} + 272")
pea_expect_test(fmi_plant_sim_steps_foreign_fmu EXIT 0 OUTPUT "all checks passed" TIMEOUT 300 LABELS "fmi;integration"
  COMMAND ${py} ${here}/check_fmu_plant.py --build ${PROJECT_BINARY_DIR} --source ${PROJECT_SOURCE_DIR}
  --python ${PEA_PYTHON} --out ${out}/stage --lcm-url "udpm://239.255.76.67:${port_stage}?ttl=0"
  --model-tolerance-m 1e-14 --rmse-um 6.5 --rt-rmse-um 7.0)
set_tests_properties(fmi_plant_sim_steps_foreign_fmu PROPERTIES RUN_SERIAL TRUE)

# Our own exported FMU as plant_sim's actuator: the demo's loop gives the same log as
# the built-in model, sample by sample (the same plant_t behind the FMI functions).
math(EXPR port_own_builtin "${PEA_TEST_PORT_BASE} + 273")
math(EXPR port_own_fmu "${PEA_TEST_PORT_BASE} + 274")
file(WRITE ${out}/use_apa_fmu.ini "[fmu]\nfile = apa.fmu\n")
add_test(NAME fmi_plant_sim_own_fmu COMMAND ${py} ${here}/check_fmu_round_trip.py
  --run-loop ${PROJECT_SOURCE_DIR}/tools/run_loop.py --build ${PROJECT_BINARY_DIR} --out ${out}/round_trip
  --config ${experiments}/seed000_pi_demo.ini --plant-config ${apa_ini} --fmu-config ${out}/use_apa_fmu.ini
  --duration-s 1 --url-builtin "udpm://239.255.76.67:${port_own_builtin}?ttl=0"
  --url-fmu "udpm://239.255.76.67:${port_own_fmu}?ttl=0")
set_tests_properties(fmi_plant_sim_own_fmu PROPERTIES FIXTURES_REQUIRED fmi_apa_fmu LABELS "fmi;integration"
  TIMEOUT 300)

# Bad FMUs given to plant_sim: one line naming the FMU and the fault, exit 2, before
# anything runs; a doStep that fails mid-run (our FMU takes whole samples of its own
# period: 1.5 of them refused) a fatal fmu_step_failed event with the FMU's message, exit 3.
math(EXPR port_alone "${PEA_TEST_PORT_BASE} + 276")
set(plant_sim $<TARGET_FILE:plant_sim> --wait-for= --insecure --mode realtime --duration-s 0.01
  --lcm-url "udpm://239.255.76.67:${port_alone}?ttl=0")
# (no_output.fmu renamed position_m, the output these ask for)
foreach(bad "version3:fmiVersion '3.0', this import reads FMI 2.0"
            "no_output:no Real variable 'position_m' \\(the output\\)"
            "bad_binary:the binary binaries/linux64/[a-z_]*.so does not load"
            "not_a_zip:not_a_zip.fmu: not a readable FMU \\(zip\\)")
  string(FIND "${bad}" ":" colon)
  string(SUBSTRING "${bad}" 0 ${colon} name)
  math(EXPR colon "${colon} + 1")
  string(SUBSTRING "${bad}" ${colon} -1 reason)
  file(WRITE ${out}/use_${name}.ini "[fmu]\nfile = ${name}.fmu\noutput = position_m\n")
  pea_expect_test(fmi_plant_sim_refuses_${name} EXIT 2 OUTPUT "plant_sim: \\[fmu\\] [^\n]*${reason}" LABELS fmi
    COMMAND ${plant_sim} --config ${apa_ini} --config ${out}/use_${name}.ini)
  set_tests_properties(fmi_plant_sim_refuses_${name} PROPERTIES FIXTURES_REQUIRED fmi_bad_fmus)
endforeach()
file(WRITE ${out}/step_and_half.ini "[plant]\nsample_period_s = 1.5e-4\n[fmu]\nfile = apa.fmu\n")
pea_expect_test(fmi_plant_sim_fmu_step_fails EXIT 3 OUTPUT "fmu_step_failed: the FMU's doStep failed at sample 0: [^\n]+"
  LABELS fmi COMMAND ${plant_sim} --config ${apa_ini} --config ${out}/step_and_half.ini)
set_tests_properties(fmi_plant_sim_fmu_step_fails PROPERTIES FIXTURES_REQUIRED fmi_apa_fmu)
