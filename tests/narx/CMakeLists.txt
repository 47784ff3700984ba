# NARX model of seed 004 (docs/papers.md; controller/narx, controller/mpc_narx): a network trained by
# tools/train_narx.py on simulated data (simulate_hysteresis.py, independent of
# plant_sim), then the C inference checked against the tool's own predictions, and the
# NARX MPC checked against a dense scan of its cost and in a closed loop on the CVODE
# plant. All label unit; no LCM (no ports used).
set(out ${CMAKE_CURRENT_BINARY_DIR}/narx_out)
file(MAKE_DIRECTORY ${out})
set(here ${CMAKE_CURRENT_LIST_DIR})
set(train ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/train_narx.py)

# 4 s of a 150 V triangle of 2 s period at 1 kHz (seed 004 trains on 20 s of a 10 s
# period; shortened to keep the test's training to seconds), plus random steps of
# +-15 V held 1-20 ms, so that the network sees moves an MPC may try.
add_test(NAME narx_simulate COMMAND ${PEA_PYTHON} ${here}/simulate_hysteresis.py -o ${out}/sim.csv
  --duration-s 4 --period-s 2 --steps-V 15 --step-hold-s 0.01)
set_tests_properties(narx_simulate PROPERTIES LABELS "unit;setup" TIMEOUT 60 FIXTURES_SETUP narx_sim)
# Eq. (2) with Np = 6 (the MPC's horizon), and a one-step Eq. (1) network without the
# derivative input or past inputs (the other layout the C side must read).
add_test(NAME narx_train_np6 COMMAND ${train} --csv ${out}/sim.csv -o ${out}/np6.txt --horizon 6
  --hidden 16,16 --epochs 200 --batch 128 --print-every 50 --predictions ${out}/np6_pred.csv --curve ${out}/np6_curve.csv)
add_test(NAME narx_train_np1 COMMAND ${train} --csv ${out}/sim.csv -o ${out}/np1.txt --horizon 1
  --past-u 0 --no-derivative --past-y 3 --hidden 8 --epochs 30 --batch 256 --print-every 10
  --predictions ${out}/np1_pred.csv)
set_tests_properties(narx_train_np6 narx_train_np1 PROPERTIES LABELS "unit;setup" TIMEOUT 120
  FIXTURES_REQUIRED narx_sim FIXTURES_SETUP narx_nets)

function(narx_test name)
  add_executable(${name} ${here}/${name}.c)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE pea_control PkgConfig::CMOCKA ${MATH_LIBRARY} ${ARGN})
  # count allocations in the step functions
  target_link_options(${name} PRIVATE -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc)
  pea_warnings(${name})
endfunction()
narx_test(test_narx)
narx_test(test_lstm_narx)
narx_test(test_mpc_lstm)
narx_test(test_mpc_narx pea_plant)

add_test(NAME test_narx COMMAND test_narx ${out}/np6.txt ${out}/np6_pred.csv ${out}/np1.txt ${out}/np1_pred.csv
  WORKING_DIRECTORY ${out})
add_test(NAME test_mpc_narx COMMAND test_mpc_narx ${out}/np6.txt ${out}/np1.txt
  ${PROJECT_SOURCE_DIR}/config/actuators/pk4fyc2.ini)
set_tests_properties(test_narx test_mpc_narx PROPERTIES LABELS unit TIMEOUT 60 FIXTURES_REQUIRED narx_nets)

# Seed 004's network (dense + LSTM, inputs voltage and displacement derivative) trained with
# JAX by tools/train_lstm_narx.py, small for CI (dense 16,16 + LSTM 8; the report trains
# the paper's 200,200 + 100), then the C inference checked against JAX's forward pass.
# Both input sets: seed 004's u, dy (lstm.txt) and u, dy, y (lstm_y.txt).
set(lstm_train ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/train_lstm_narx.py --csv ${out}/sim.csv
  --dense 16,16 --lstm 8 --epochs 100 --window 50 --warmup 20 --batch 4 --learning-rate 5e-3 --eval-every 10)
add_test(NAME lstm_narx_train COMMAND ${lstm_train} -o ${out}/lstm.txt --predictions ${out}/lstm_pred.csv
  --curve ${out}/lstm_curve.csv)
add_test(NAME lstm_narx_train_y COMMAND ${lstm_train} --inputs u,dy,y -o ${out}/lstm_y.txt
  --predictions ${out}/lstm_y_pred.csv --curve ${out}/lstm_y_curve.csv)
set_tests_properties(lstm_narx_train lstm_narx_train_y PROPERTIES LABELS "unit;setup" TIMEOUT 180
  FIXTURES_REQUIRED narx_sim FIXTURES_SETUP lstm_net)
add_test(NAME test_lstm_narx COMMAND test_lstm_narx ${out}/lstm.txt ${out}/lstm_pred.csv WORKING_DIRECTORY ${out})
add_test(NAME test_lstm_narx_y COMMAND test_lstm_narx ${out}/lstm_y.txt ${out}/lstm_y_pred.csv
  WORKING_DIRECTORY ${out})
add_test(NAME test_mpc_lstm COMMAND test_mpc_lstm ${out}/lstm_y.txt)
set_tests_properties(test_lstm_narx test_lstm_narx_y test_mpc_lstm PROPERTIES LABELS unit TIMEOUT 60 FIXTURES_REQUIRED lstm_net)

# The controller node with [mpc] narx_file in a lockstep loop on plant_sim (PK4FYC2 at
# 1 kHz; tools/run_loop.py), its decisions and tracking checked by check_narx_loop.py
# in numpy (label integration). Port PEA_TEST_PORT_BASE + 190 (this module's range
# 190..209). The relative narx_file of the override is resolved against its folder.
math(EXPR narx_loop_port "${PEA_TEST_PORT_BASE} + 190")
file(WRITE ${out}/use_np6.ini "[mpc]\nnarx_file = np6.txt\n")
add_test(NAME narx_controller_loop COMMAND env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON}
  ${here}/check_narx_loop.py --build ${PROJECT_BINARY_DIR} --log ${out}/loop.lcmlog --port ${narx_loop_port}
  --config ${here}/narx_loop.ini --config ${out}/use_np6.ini
  --plant-config ${PROJECT_SOURCE_DIR}/config/actuators/pk4fyc2.ini --weights ${out}/np6.txt
  --duration-s 3 --settle-s 1)
set_tests_properties(narx_controller_loop PROPERTIES LABELS integration TIMEOUT 120 FIXTURES_REQUIRED narx_nets)

# The controller with [mpc] lstm_file (mpc_lstm.h) in the same lockstep loop: seed 004's
# Np 6, Nc 1, its decisions checked against a numpy grid of the cost (check_lstm_loop.py),
# and Nc 3 (tracking and trust region only), on the u, dy, y network. Ports PEA_TEST_PORT_BASE + 191, 192.
file(WRITE ${out}/use_lstm.ini "[mpc]\nlstm_file = lstm_y.txt\n")
file(WRITE ${out}/use_lstm_nc3.ini "[mpc]\nlstm_file = lstm_y.txt\ncontrol_horizon = 3\n")
foreach(nc 1 3)
  math(EXPR lstm_loop_port "${PEA_TEST_PORT_BASE} + 190 + (${nc} + 1) / 2")
  set(override use_lstm.ini)
  if(nc EQUAL 3)
    set(override use_lstm_nc3.ini)
  endif()
  add_test(NAME lstm_controller_loop_nc${nc} COMMAND env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON}
    ${here}/check_lstm_loop.py --build ${PROJECT_BINARY_DIR} --log ${out}/lstm_loop_nc${nc}.lcmlog
    --port ${lstm_loop_port} --config ${here}/narx_loop.ini --config ${out}/${override}
    --plant-config ${PROJECT_SOURCE_DIR}/config/actuators/pk4fyc2.ini --weights ${out}/lstm_y.txt
    --control-horizon ${nc} --duration-s 3 --settle-s 1)
  set_tests_properties(lstm_controller_loop_nc${nc} PROPERTIES LABELS integration TIMEOUT 120
    FIXTURES_REQUIRED lstm_net)
endforeach()
