# The tools' own tests (tools/): exports of a log into MCAP, Parquet, MAT and CSV, read
# back with each format's own reader. Ports PEA_TEST_PORT_BASE + 240..249 (this folder's).
set(out ${CMAKE_CURRENT_BINARY_DIR}/out)
file(MAKE_DIRECTORY ${out})
set(py env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON})
set(here ${CMAKE_CURRENT_SOURCE_DIR})
math(EXPR export_port "${PEA_TEST_PORT_BASE} + 240")

# A rotated log (the logger node, 0.25 MiB parts) of every pea type with edge values.
pea_expect_test(tools_rotated_log_of_every_type EXIT 0 OUTPUT "all checks passed" LABELS setup integration
  TIMEOUT 120 COMMAND ${py} ${here}/make_rotated_log.py --build ${PROJECT_BINARY_DIR} --out ${out}/rotated
  --port ${export_port})
set_tests_properties(tools_rotated_log_of_every_type PROPERTIES FIXTURES_SETUP tools_rotated_log)
foreach(format mcap parquet mat csv)
  pea_expect_test(tools_export_${format}_round_trip EXIT 0 OUTPUT "all checks passed" LABELS integration
    TIMEOUT 180 COMMAND ${py} ${here}/check_export_formats.py --python ${PEA_PYTHON}
    --tool ${PROJECT_SOURCE_DIR}/tools/export_log.py --parts ${out}/rotated --format ${format} --out ${out})
  set_tests_properties(tools_export_${format}_round_trip PROPERTIES FIXTURES_REQUIRED tools_rotated_log)
endforeach()

# ./hil live: a client of the protocol (websockets) against the bridge while a signed
# lockstep loop runs; the committed layout is what tools/foxglove_layout.py writes.
math(EXPR live_port "${PEA_TEST_PORT_BASE} + 241")
pea_expect_test(tools_live_foxglove_bridge EXIT 0 OUTPUT "all checks passed" LABELS integration TIMEOUT 400
  COMMAND ${py} ${here}/check_live.py --python ${PEA_PYTHON} --tool ${PROJECT_SOURCE_DIR}/tools/live.py
  --run-loop ${PROJECT_SOURCE_DIR}/tools/run_loop.py --keygen ${PROJECT_SOURCE_DIR}/tools/keygen.sh
  --build ${PROJECT_BINARY_DIR} --out ${out}/live --port ${live_port} --duration-s 2)
pea_expect_test(tools_foxglove_layout_committed EXIT 0 OUTPUT "as tools/foxglove_layout.py writes it" LABELS unit
  COMMAND ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/foxglove_layout.py --check)

# ./hil top hears a known traffic (two senders, seq gaps, a raw channel) over udpm.
math(EXPR top_port "${PEA_TEST_PORT_BASE} + 242")
pea_expect_test(tools_top_terminal_spy EXIT 0 OUTPUT "all checks passed" LABELS integration TIMEOUT 120
  COMMAND ${py} ${here}/check_top.py --python ${PEA_PYTHON} --tool ${PROJECT_SOURCE_DIR}/tools/top.py --port ${top_port})

# ./hil frf against a resonator known in closed form, excited by tools/chirp.py's sweep.
math(EXPR frf_port "${PEA_TEST_PORT_BASE} + 243")
pea_expect_test(tools_frf_of_a_known_resonator EXIT 0 OUTPUT "all checks passed" LABELS integration TIMEOUT 180
  COMMAND ${py} ${here}/check_frf.py --python ${PEA_PYTHON} --frf ${PROJECT_SOURCE_DIR}/tools/frf.py
  --chirp ${PROJECT_SOURCE_DIR}/tools/chirp.py --build ${PROJECT_BINARY_DIR} --out ${out}/frf --port ${frf_port})

# ./hil param: list, get, set (applied, refused with the node's reason), save and load
# against a keyed controller and plant_sim in a run (real processes, real multicast).
math(EXPR param_port "${PEA_TEST_PORT_BASE} + 244")
pea_expect_test(tools_param_registry EXIT 0 OUTPUT "all checks passed" LABELS integration TIMEOUT 300
  COMMAND ${py} ${here}/check_param_registry.py --python ${PEA_PYTHON} --tool ${PROJECT_SOURCE_DIR}/tools/param_registry.py
  --keygen ${PROJECT_SOURCE_DIR}/tools/keygen.sh --build ${PROJECT_BINARY_DIR} --out ${out}/param --port ${param_port})
