# tools/report.py (./hil report): a quick end-to-end run of the seed-000 (docs/papers.md) subset
# (identification run, Bouc-Wen and linear fits from its log, open loop / FF / FF+PI in
# lockstep, two at a time, on the --lcm-url given) that fails unless the paper's ordering FF+PI < FF < open
# loop holds, pea_metrics agrees with numpy on every log, and the tables, figures and
# Markdown are written. Ports PEA_TEST_PORT_BASE + 130..132 (the report's range).
math(EXPR report_port "${PEA_TEST_PORT_BASE} + 130")
set(out ${CMAKE_CURRENT_BINARY_DIR}/out)
add_test(NAME report_seed000_end_to_end COMMAND sh -c
  "rm -rf '${out}' && ${PEA_PYTHON} '${PROJECT_SOURCE_DIR}/tools/report.py' --build '${PROJECT_BINARY_DIR}' --only seed000 --out '${out}' --lcm-url 'udpm://239.255.76.67:${report_port}?ttl=0' --jobs 2 && grep -q '^| FF+PI |' '${out}/README.md' && grep -q 'ok: seed 000: FF+PI < FF < open loop' '${out}/README.md' && test -s '${out}/seed000_tracking.png' && test -s '${out}/seed000_hysteresis.png'")
set_tests_properties(report_seed000_end_to_end PROPERTIES LABELS integration TIMEOUT 400
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python")
# A tracking experiment whose identification file does not exist is refused (exit 2)
# before anything runs.
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/bad/seed999_bad.ini
  "[experiment]\nkind = tracking\nseed = 999\nactuator = ${PROJECT_SOURCE_DIR}/config/actuators/apa230l.ini\nidentification = missing.ini\nidentify = bouc-wen\nduration_s = 1\n")
pea_expect_test(report_refuses_bad_experiment LABELS integration TIMEOUT 30 EXIT 2
  OUTPUT "no such file: .*missing.ini"
  COMMAND ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/report.py --build ${PROJECT_BINARY_DIR}
          --experiments ${CMAKE_CURRENT_BINARY_DIR}/bad --out ${CMAKE_CURRENT_BINARY_DIR}/bad_out)
# A typo in an [experiment] key is refused with its line, not read as the default.
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/typo/seed999_typo.ini
  "[experiment]\nkind = tracking\nseed = 999\nactuator = ${PROJECT_SOURCE_DIR}/config/actuators/apa230l.ini\nidentfy = bouc-wen\nduration_s = 1\n")
pea_expect_test(report_refuses_unknown_experiment_key LABELS integration TIMEOUT 30 EXIT 2
  OUTPUT "seed999_typo.ini:5: \\[experiment\\] unknown key 'identfy' \\(keys: actuator, column, duration_s"
  COMMAND ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/report.py --build ${PROJECT_BINARY_DIR}
          --experiments ${CMAKE_CURRENT_BINARY_DIR}/typo --out ${CMAKE_CURRENT_BINARY_DIR}/typo_out)
# A failed run's text keeps the node's error that comes before 2 kB of other output.
pea_expect_test(report_failure_text_is_whole LABELS unit EXIT 0
  OUTPUT "seed999: run_loop exit 2:\n    plant_sim: x.ini:3: unknown section \\[sensors\\]\n    filler line of other output\n.*    filler line of other output\n    run_loop: nodes failed\n$"
  COMMAND ${PEA_PYTHON} -c "import sys; sys.path.insert(0, '${PROJECT_SOURCE_DIR}/tools'); import report; print(report.failure_text('seed999', 2, 'plant_sim: x.ini:3: unknown section [sensors]\\n' + 'filler line of other output\\n' * 40 + 'run_loop: nodes failed\\n'))")
# Its runs' LCM URLs (./hil report honours --lcm-url and $LCM_DEFAULT_URL): the user's
# group and options on port + i for the i-th concurrent run; the report's own without.
pea_expect_test(report_lcm_urls_per_job LABELS unit EXIT 0
  OUTPUT "^udpm://239.1.2.3:9000\\?ttl=1 udpm://239.1.2.3:9001\\?ttl=1 udpm://239.5.5.5:7668 udpm://239.255.76.67:7681\\?ttl=0 tcpq://h:1\n$"
  COMMAND ${PEA_PYTHON} -c "import sys; sys.path.insert(0, '${PROJECT_SOURCE_DIR}/tools'); import report; print(report.job_url('udpm://239.1.2.3:9000?ttl=1', 7680, 0), report.job_url('udpm://239.1.2.3:9000?ttl=1', 7680, 1), report.job_url('udpm://239.5.5.5', 7680, 1), report.job_url(None, 7680, 1), report.job_url('tcpq://h:1', 7680, 1))")
# Seed 004's noise floor (issue 23.2): the MPC and PID loops holding 19.7 um on the
# PK4FYC2 with 1 nm sensor noise; each floor at least that noise and within 1.6x of it
# (measured 1.30 and 1.18 nm), shown in the report's floor table.
math(EXPR floor_port "${PEA_TEST_PORT_BASE} + 132")
set(floor_out ${CMAKE_CURRENT_BINARY_DIR}/floor_out)
pea_expect_test(report_seed004_noise_floor LABELS integration TIMEOUT 400 EXIT 0 OUTPUT "all checks passed"
  COMMAND sh -c "rm -rf '${floor_out}' && env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON} '${PROJECT_SOURCE_DIR}/tools/report.py' --build '${PROJECT_BINARY_DIR}' --only seed004_mpc_noise --only seed004_pid_noise --out '${floor_out}' --lcm-url 'udpm://239.255.76.67:${floor_port}?ttl=0' --jobs 1 > '${floor_out}.log' 2>&1; rc=$?; ${PEA_PYTHON} '${CMAKE_CURRENT_SOURCE_DIR}/check_noise_floor.py' '${floor_out}' '${PROJECT_SOURCE_DIR}/config/actuators/pk4fyc2.ini' --max-factor 1.6 || exit 1; [ $rc -eq 0 ] || { echo \"report exit $rc\"; tail -5 '${floor_out}.log'; exit 1; }")
# The report's scheduler (issue 24.4): a fit runs as soon as its identification log is
# written and unblocks its tracking runs; the lowest priority first; every task once.
pea_expect_test(report_run_graph_order LABELS unit EXIT 0 OUTPUT "all checks passed"
  COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/check_run_graph.py)
# The papers' experiments on an actuator that is no preset (issue 23.4): `./hil report
# --actuator tests/report/lab_stack.ini --only seed000` (0-100 V, lever 4, alpha 0.35)
# holds seed 000's ordering, and check_actuator.py judges from the logs that the runs
# used that amplifier's range and a reference it reaches (measured 0.151 % max |e|), and
# that the tables are labelled from the data. Port PEA_TEST_PORT_BASE + 133.
math(EXPR actuator_port "${PEA_TEST_PORT_BASE} + 133")
set(actuator_out ${CMAKE_CURRENT_BINARY_DIR}/actuator_out)
pea_expect_test(report_actuator_not_a_preset LABELS integration TIMEOUT 400 EXIT 0 OUTPUT "all checks passed"
  COMMAND sh -c "rm -rf '${actuator_out}' && env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON} '${PROJECT_SOURCE_DIR}/tools/report.py' --build '${PROJECT_BINARY_DIR}' --only seed000 --actuator '${CMAKE_CURRENT_SOURCE_DIR}/lab_stack.ini' --out '${actuator_out}' --lcm-url 'udpm://239.255.76.67:${actuator_port}?ttl=0' --jobs 2 > '${actuator_out}.log' 2>&1; rc=$?; env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON} '${CMAKE_CURRENT_SOURCE_DIR}/check_actuator.py' '${actuator_out}' '${CMAKE_CURRENT_SOURCE_DIR}/lab_stack.ini' --max-error-percent 0.5 || { tail -5 '${actuator_out}.log'; exit 1; }; [ $rc -eq 0 ] || { echo \"report exit $rc\"; tail -5 '${actuator_out}.log'; exit 1; }")
# A --actuator file plant_sim refuses stops the report before anything runs (exit 2).
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/bad_actuator.ini "[amplifier]\nmin_V = 10\nmax_V = 5\n")
pea_expect_test(report_actuator_refused LABELS integration TIMEOUT 30 EXIT 2
  OUTPUT "report: --actuator: .*bad_actuator.ini"
  COMMAND ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/report.py --build ${PROJECT_BINARY_DIR} --only seed000
          --actuator ${CMAKE_CURRENT_BINARY_DIR}/bad_actuator.ini --out ${CMAKE_CURRENT_BINARY_DIR}/bad_actuator_out)
