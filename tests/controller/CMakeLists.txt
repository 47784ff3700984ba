# controller/ tests: cmocka units (label unit) and closed loops against plant_sim in
# lockstep (label integration).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

function(controller_unit_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE ${T_LIBS} PkgConfig::CMOCKA ${MATH_LIBRARY})
  pea_warnings(${name})
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS unit TIMEOUT 60)
endfunction()

pea_unit_test(test_pid SOURCES test_pid.c LIBS pea_control)
pea_unit_test(test_metrics SOURCES test_metrics.c LIBS pea_control)
pea_unit_test(test_reference SOURCES test_reference.c LIBS pea_control)
controller_unit_test(test_controller_pid SOURCES test_pid_gains.c LIBS pea_control)
controller_unit_test(test_controller_reference SOURCES test_reference_kinds.c LIBS pea_control)
controller_unit_test(test_controller_feedforward SOURCES test_feedforward.c LIBS pea_control)
target_compile_definitions(test_controller_feedforward PRIVATE PEA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
controller_unit_test(test_controller_law SOURCES test_control_law.c LIBS pea_control)
controller_unit_test(test_controller_mpc SOURCES test_mpc.c LIBS pea_control)

# The Eigen part rebuilt with EIGEN_RUNTIME_NO_MALLOC and assertions enabled
# (-UNDEBUG: Eigen checks the flag through eigen_assert).
controller_unit_test(test_controller_mpc_no_malloc
  SOURCES test_mpc_no_malloc.cpp ${PROJECT_SOURCE_DIR}/controller/mpc.cpp LIBS Eigen3::Eigen)
target_include_directories(test_controller_mpc_no_malloc PRIVATE ${PROJECT_SOURCE_DIR}/controller)
target_compile_definitions(test_controller_mpc_no_malloc PRIVATE EIGEN_RUNTIME_NO_MALLOC)
target_compile_options(test_controller_mpc_no_malloc PRIVATE -UNDEBUG)

# ---- closed loops against plant_sim in lockstep (label integration) ----------------
# Ports PEA_TEST_PORT_BASE + 60..79 (the controller's range; offsets 10..29 below
# plus 50). Models are identified from logged excitation runs, never from the presets.
set(out ${CMAKE_CURRENT_BINARY_DIR}/out)
file(MAKE_DIRECTORY ${out})
set(py env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON})
set(here ${CMAKE_CURRENT_SOURCE_DIR})
set(cfg ${PROJECT_SOURCE_DIR}/config/controllers)
set(loop ${py} ${here}/check_loop.py --build ${PROJECT_BINARY_DIR} --run-loop ${PROJECT_SOURCE_DIR}/tools/run_loop.py)
set(identify ${py} ${PROJECT_SOURCE_DIR}/tools/identify_from_log.py --identify $<TARGET_FILE:pea_identify>)
function(ctl_port offset var)
  math(EXPR p "${PEA_TEST_PORT_BASE} + 50 + ${offset}")
  set(${var} ${p} PARENT_SCOPE)
endfunction()
function(ctl_test name)
  cmake_parse_arguments(T "" "SETUP" "REQUIRES;COMMAND" ${ARGN})
  add_test(NAME ${name} COMMAND ${T_COMMAND})
  set_tests_properties(${name} PROPERTIES LABELS integration TIMEOUT 150)
  if(T_SETUP) # a set-up step (label setup: ctest -LE setup runs the checks alone)
    set_tests_properties(${name} PROPERTIES FIXTURES_SETUP ${T_SETUP} LABELS "integration;setup")
  endif()
  if(T_REQUIRES)
    set_tests_properties(${name} PROPERTIES FIXTURES_REQUIRED "${T_REQUIRES}")
  endif()
endfunction()
# The identified params files reach the committed configs through a small override.
file(WRITE ${out}/use_bouc_wen.ini "[feedforward]\nparams_file = ${out}/bouc_wen.ini\n")
file(WRITE ${out}/use_mpi.ini "[feedforward]\nparams_file = ${out}/mpi.ini\n")
file(WRITE ${out}/use_memory_pi.ini "[feedforward]\nparams_file = ${out}/memory_pi.ini\n")
file(WRITE ${out}/use_arx.ini "[mpc]\nmodel_file = ${out}/arx.ini\n")
file(WRITE ${out}/silence.ini "[controller]\nsensor_timeout_periods = 2000\n") # 0.2 s at 10 kHz

# Seed 000 (docs/papers.md): 0-150 V 1 Hz sine, open loop -> Bouc-Wen and MPI params.
ctl_port(10 p)
ctl_test(ctl_excitation_seed000 SETUP ctl_exc000 COMMAND ${loop} --log ${out}/exc000.lcmlog --port ${p}
  --config ${cfg}/seed000_excitation.ini --duration-s 2 --mode 2)
ctl_test(ctl_identify_bouc_wen SETUP ctl_bw REQUIRES ctl_exc000 COMMAND ${identify}
  --log ${out}/exc000.lcmlog --model bouc-wen --out ${out}/bouc_wen.ini)
# (7 plays, 3 dead zones keep the test quick)
ctl_test(ctl_identify_mpi SETUP ctl_mpi REQUIRES ctl_exc000 COMMAND ${identify}
  --log ${out}/exc000.lcmlog --model mpi --out ${out}/mpi.ini -- --plays 7 --dead-zones 3)

# FF alone (seed 000 reports 1.8 % of range in simulation; here the model structure is
# exact and the sensor noiseless, so the bound is 1 % of the 200 um range).
ctl_port(11 p)
ctl_test(ctl_loop_ff_bouc_wen REQUIRES ctl_bw COMMAND ${loop} --log ${out}/ff_bw.lcmlog --port ${p}
  --config ${cfg}/seed000_ff_bouc_wen.ini --config ${out}/use_bouc_wen.ini --duration-s 2 --settle-s 1
  --max-error-um 2.0 --rmse-um 1.0 --mode 2)
# FF + PI: 0.05 % of range.
ctl_port(12 p)
ctl_test(ctl_loop_ff_fb_bouc_wen REQUIRES ctl_bw COMMAND ${loop} --log ${out}/ff_fb_bw.lcmlog --port ${p}
  --config ${cfg}/seed000_ff_fb_bouc_wen.ini --config ${out}/use_bouc_wen.ini --duration-s 2 --settle-s 1
  --max-error-um 0.1 --rmse-um 0.05 --mode 3)
# Seed 001 multirate: inverse MPI at 10 kHz, PID at 1 kHz; checks the two rates too.
ctl_port(13 p)
ctl_test(ctl_loop_multirate_mpi REQUIRES ctl_mpi COMMAND ${loop} --log ${out}/multirate.lcmlog --port ${p}
  --config ${cfg}/seed001_multirate_mpi.ini --config ${out}/use_mpi.ini --duration-s 2 --settle-s 1
  --max-error-um 1.5 --rmse-um 0.5 --mode 3 --multirate 10)

# Seed 003: staircase excitation -> M(p) levels -> M(p) FF + PI on a triangle.
ctl_port(14 p)
ctl_test(ctl_excitation_seed003 SETUP ctl_exc003 COMMAND ${loop} --log ${out}/exc003.lcmlog --port ${p}
  --config ${cfg}/seed003_staircase_excitation.ini --duration-s 1)
ctl_test(ctl_identify_memory_pi SETUP ctl_mp REQUIRES ctl_exc003 COMMAND ${identify}
  --log ${out}/exc003.lcmlog --model memory-pi --out ${out}/memory_pi.ini -- --levels 4)
ctl_port(15 p)
ctl_test(ctl_loop_memory_pi_ff_fb REQUIRES ctl_mp COMMAND ${loop} --log ${out}/memory_pi.lcmlog --port ${p}
  --config ${cfg}/seed003_memory_pi_fb.ini --config ${out}/use_memory_pi.ini --duration-s 2 --settle-s 1
  --max-error-um 0.2 --rmse-um 0.1 --mode 3)

# Seed 004 at 1 kHz: step excitation -> ARX -> MPC (6, 1) on the 0-10 V driver input.
ctl_port(16 p)
ctl_test(ctl_excitation_seed004 SETUP ctl_exc004 COMMAND ${loop} --log ${out}/exc004.lcmlog --port ${p}
  --config ${cfg}/seed004_excitation.ini --plant-config ${cfg}/plant_1kHz.ini --duration-s 1.2)
ctl_test(ctl_identify_arx SETUP ctl_arx REQUIRES ctl_exc004 COMMAND ${identify}
  --log ${out}/exc004.lcmlog --model arx --na 1 --nb 1 --out ${out}/arx.ini)
ctl_port(17 p)
ctl_test(ctl_loop_mpc REQUIRES ctl_arx COMMAND ${loop} --log ${out}/mpc.lcmlog --port ${p}
  --config ${cfg}/seed004_mpc.ini --config ${out}/use_arx.ini --plant-config ${cfg}/plant_1kHz.ini
  --duration-s 2 --settle-s 1 --max-error-um 3.0 --rmse-um 2.0 --mode 4)
# MPC over the Bouc-Wen inverse, control horizon 3 (beyond the paper).
ctl_port(18 p)
ctl_test(ctl_loop_mpc_inverse REQUIRES ctl_bw COMMAND ${loop} --log ${out}/mpc_inverse.lcmlog --port ${p}
  --config ${cfg}/seed004_mpc_inverse.ini --config ${out}/use_bouc_wen.ini --plant-config ${cfg}/plant_1kHz.ini
  --duration-s 2 --settle-s 1 --max-error-um 0.1 --rmse-um 0.05 --mode 4)

# PI with a bumpless kp change over PEA_PARAM mid-run (the demo's defaults).
ctl_port(19 p)
ctl_test(ctl_loop_pid_param_change COMMAND ${py} ${here}/check_param.py --build ${PROJECT_BINARY_DIR}
  --run-loop ${PROJECT_SOURCE_DIR}/tools/run_loop.py --log ${out}/param.lcmlog --port ${p}
  --duration-s 2 --at-s 1.2 --max-error-um 1.0)
# The same keyed: the controller takes only requests signed with the rig's key.
ctl_port(21 p_signed)
add_test(NAME ctl_param_key_setup COMMAND sh -c
  "rm -f ${out}/param.key && ${PROJECT_SOURCE_DIR}/tools/keygen.sh ${out}/param.key")
set_tests_properties(ctl_param_key_setup PROPERTIES FIXTURES_SETUP ctl_param_key LABELS "integration;setup")
ctl_test(ctl_loop_pid_param_signed REQUIRES ctl_param_key COMMAND ${py} ${here}/check_param.py
  --build ${PROJECT_BINARY_DIR} --run-loop ${PROJECT_SOURCE_DIR}/tools/run_loop.py --log ${out}/param_signed.lcmlog
  --port ${p_signed} --duration-s 2 --at-s 1.2 --max-error-um 1.0 --key-file ${out}/param.key)

# Sensor silence for N periods: fault event, commanding stops.
ctl_port(20 p)
ctl_test(ctl_sensor_silence COMMAND ${py} ${here}/check_sensor_silence.py --controller $<TARGET_FILE:controller>
  --config ${out}/silence.ini --port ${p})

# Command line: --help documents every key; --print-config reads back to itself; a
# feedforward without its params file is refused with exit 2.
add_test(NAME ctl_cli_help_documents_every_key COMMAND sh -c
  "h=$($<TARGET_FILE:controller> --help) && for k in $($<TARGET_FILE:controller> --print-config | sed -n 's/ = .*//p'); do echo \"$h\" | grep -q -- \"$k\" || { echo \"--help lacks $k\"; exit 1; }; done")
add_test(NAME ctl_cli_print_config_round_trip COMMAND bash -c
  "c=$($<TARGET_FILE:controller> --config ${cfg}/seed004_mpc_inverse.ini --config ${out}/use_bouc_wen.ini --print-config) && echo \"$c\" > ${out}/printed.ini && cmp <(echo \"$c\") <($<TARGET_FILE:controller> --config ${out}/printed.ini --print-config)")
pea_expect_test(ctl_cli_ff_without_params EXIT 2 OUTPUT "needs params_file"
  COMMAND $<TARGET_FILE:controller> --config ${cfg}/seed000_ff_bouc_wen.ini)
set_tests_properties(ctl_cli_help_documents_every_key ctl_cli_print_config_round_trip ctl_cli_ff_without_params
  PROPERTIES LABELS integration)
set_tests_properties(ctl_cli_print_config_round_trip PROPERTIES FIXTURES_REQUIRED ctl_bw)

# Seed 003's per-level error report (pea_metrics --per-level) against numpy.
add_test(NAME ctl_metrics_per_level_match_numpy COMMAND ${py} ${here}/check_per_level.py
  --metrics $<TARGET_FILE:pea_metrics> --config ${cfg}/seed003_staircase_excitation.ini --log ${out}/exc003.lcmlog)
set_tests_properties(ctl_metrics_per_level_match_numpy PROPERTIES LABELS integration FIXTURES_REQUIRED ctl_exc003)

# Seed 003's acceleration feedforward u_ff = k_fa r'' on the P-611.1S-like stage (350 Hz):
# seed 001's identification run (0-100 V, 1 Hz) -> MPI (10 plays, 4 dead zones, as seed
# 001's controller), then FF alone on a 150 Hz sine of 58 um: run 1 at k_fa = 0, three
# steps of tools/tune_acceleration_ff.py, each followed by a run. The tuned k_fa must
# match the optimum computed from the preset (m/(k G) with the lags, G from its MPI:
# within 5 %; a steady-state model of the stage: within 1.5 %), decorrelate the error
# from r'' (|corr| <= 0.02) and cut the RMSE >= 1.8x; what is left (<= 3.2 um RMSE)
# is the lag of amplifier, sample-hold and damping, in quadrature with r'', which no
# acceleration term removes.
file(WRITE ${out}/use_mpi_p611.ini "[feedforward]\nparams_file = ${out}/mpi_p611.ini\n")
set(p611 ${PROJECT_SOURCE_DIR}/config/actuators/p611_1s.ini)
ctl_port(22 p)
ctl_test(ctl_excitation_p611 SETUP ctl_exc611 COMMAND ${loop} --log ${out}/exc611.lcmlog --port ${p}
  --config ${PROJECT_SOURCE_DIR}/config/experiments/seed001_identification.ini --plant-config ${p611}
  --duration-s 2 --mode 2)
ctl_test(ctl_identify_mpi_p611 SETUP ctl_mpi611 REQUIRES ctl_exc611 COMMAND ${identify}
  --log ${out}/exc611.lcmlog --model mpi --out ${out}/mpi_p611.ini -- --plays 10 --dead-zones 4)
ctl_port(23 p)
ctl_test(ctl_loop_acceleration_ff_tuning REQUIRES ctl_mpi611 COMMAND ${py} ${here}/check_acceleration_ff.py
  --build ${PROJECT_BINARY_DIR} --run-loop ${PROJECT_SOURCE_DIR}/tools/run_loop.py
  --tool ${PROJECT_SOURCE_DIR}/tools/tune_acceleration_ff.py --out ${out}/acceleration_ff --port ${p}
  --config ${cfg}/seed003_acceleration_ff.ini --config ${out}/use_mpi_p611.ini --plant-config ${p611}
  --preset ${p611} --duration-s 1 --settle-s 0.1 --steps 3 --max-correlation 0.02 --rmse-factor 1.8
  --max-error-um 5.0 --rmse-um 3.2 --reference-tolerance 0.05 --steady-state-tolerance 0.015
  --converged-fraction 0.02)

# PID with a filtered derivative (kd 100 V s/m, tau 0.5 ms) on a 20-200 um staircase:
# the logged u_fb recomputed with pid.h's law from the logged error (identical here:
# 0 V difference measured), the derivative peaking at 23 % of u_fb's span (>= 15 %);
# from 10 ms after each step |e| <= 2 nm (measured 0.15 nm), overshoot <= 1 um
# (measured 0.58 um; kd 250 overshoots 2.3 um).
ctl_port(24 p)
ctl_test(ctl_loop_pid_derivative COMMAND ${py} ${here}/check_pid_derivative.py --build ${PROJECT_BINARY_DIR}
  --run-loop ${PROJECT_SOURCE_DIR}/tools/run_loop.py --log ${out}/pid_derivative.lcmlog --port ${p}
  --config ${cfg}/pid_derivative.ini --duration-s 1 --rel-tol 1e-9 --min-derivative-share 0.15
  --settle-after-step-s 0.01 --max-settled-error-um 0.002 --max-overshoot-um 1.0)

# M(p) FF alone (seed 003's memory_pi_fb with the feedback off) on the same triangle.
# Measured: max |e| 5.93 um, RMSE 2.54 um (4.0 % and 1.7 % of the 150 um range); FF + PI
# above stays within 0.2 / 0.1 um. The bounds (8 / 3.5 um) keep 35 % margin and still
# fail a linear feedforward (model = linear: 15.1 / 9.05 um).
file(WRITE ${out}/mode_ff.ini "[controller]\nmode = ff\n")
ctl_port(25 p)
ctl_test(ctl_loop_memory_pi_ff REQUIRES ctl_mp COMMAND ${loop} --log ${out}/memory_pi_ff.lcmlog --port ${p}
  --config ${cfg}/seed003_memory_pi_fb.ini --config ${out}/use_memory_pi.ini --config ${out}/mode_ff.ini
  --duration-s 2 --settle-s 1 --max-error-um 8.0 --rmse-um 3.5 --mode 2)

# [reference] kind = chirp (config/experiments/chirp_frf.ini, shortened to 1 -> 500 Hz in
# 3 s) over real processes: every logged r(t_s) equals scipy.signal.chirp with
# tools/chirp.py's fade-in to 1e-12 m (measured 3e-18 m), and ./hil frf on the log finds
# a coherence median > 0.95 over 5-400 Hz (measured 1.000).
ctl_port(26 p)
pea_expect_test(ctl_chirp_reference_matches_scipy_and_frf EXIT 0 OUTPUT "all checks passed" TIMEOUT 150
  LABELS integration
  COMMAND ${py} ${here}/check_chirp.py --build ${PROJECT_BINARY_DIR} --source ${PROJECT_SOURCE_DIR}
  --python ${PEA_PYTHON} --out ${out}/chirp --lcm-url "udpm://239.255.76.67:${p}?ttl=0")

# Seed 004's MPC tuned while it runs (./hil param, real processes, real time 1 kHz, the
# ARX identified above): move_weight 1e6 applied makes the loop lag (RMS error over a
# period x70 measured; > x10 asserted), back to 0; input_max 10 -> 12 V refused in the
# run, 10 -> 8 V applied and the commands after it peak at exactly 8 x 15 = 120 V (were
# 144 V); prediction_horizon refused as fixed. Real-time pacing: run alone.
ctl_port(27 p)
pea_expect_test(ctl_mpc_tuned_mid_run EXIT 0 OUTPUT "all checks passed" TIMEOUT 200 LABELS integration
  COMMAND ${py} ${here}/check_mpc_tuning.py --python ${PEA_PYTHON} --source ${PROJECT_SOURCE_DIR}
  --build ${PROJECT_BINARY_DIR} --model-config ${out}/use_arx.ini --out ${out}/mpc_tuning
  --lcm-url "udpm://239.255.76.67:${p}?ttl=0" --move-weight 1e6 --move-ratio 10)
set_tests_properties(ctl_mpc_tuned_mid_run PROPERTIES FIXTURES_REQUIRED ctl_arx RUN_SERIAL TRUE)
