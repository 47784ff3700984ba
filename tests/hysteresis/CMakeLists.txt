# Unit tests of the hysteresis library (cmocka, one executable per module) and of the
# pea_identify command-line tool.
pea_unit_test(test_bouc_wen SOURCES test_bouc_wen.c LIBS pea_hysteresis)
foreach(name bouc_wen_observer bouc_wen_inverse prandtl_ishlinskii memory_pi identify)
  pea_unit_test(test_${name} SOURCES test_${name}.c LIBS pea_hysteresis)
endforeach()

add_test(NAME test_pea_identify_cli
  COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_pea_identify.py
          $<TARGET_FILE:pea_identify> ${CMAKE_CURRENT_BINARY_DIR}/pea_identify_cli)
set_tests_properties(test_pea_identify_cli PROPERTIES LABELS unit TIMEOUT 120)

# The actuator presets of seeds 001 and 004: their Bouc-Wen numbers are the ones
# derive_presets.py derives, and plant_sim accepts every key.
set(hysteresis_presets ${PROJECT_SOURCE_DIR}/config/actuators/p611_1s.ini
                       ${PROJECT_SOURCE_DIR}/config/actuators/pk4fyc2.ini)
add_test(NAME test_actuator_presets
  COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/derive_presets.py --check ${hysteresis_presets})
set_tests_properties(test_actuator_presets PROPERTIES LABELS unit TIMEOUT 120)
foreach(preset IN LISTS hysteresis_presets)
  get_filename_component(preset_name ${preset} NAME_WE)
  add_test(NAME test_actuator_preset_loads_${preset_name}
    COMMAND $<TARGET_FILE:plant_sim> --config ${preset} --print-config)
  set_tests_properties(test_actuator_preset_loads_${preset_name} PROPERTIES LABELS unit)
endforeach()

# Bouc-Wen of exponent n = 1, 2, 3 identified from logged runs of plant_sim simulating
# each (issue 23.3); multicast port PEA_TEST_PORT_BASE + 275.
math(EXPR exponent_port "${PEA_TEST_PORT_BASE} + 275")
pea_expect_test(identify_bouc_wen_exponents_1_2_3 EXIT 0 OUTPUT "1 passed, 0 failed" LABELS integration TIMEOUT 300
  COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${PROJECT_BINARY_DIR}/python ${PEA_PYTHON}
  ${CMAKE_CURRENT_SOURCE_DIR}/check_identify_exponent.py --build ${PROJECT_BINARY_DIR} --source ${PROJECT_SOURCE_DIR}
  --python ${PEA_PYTHON} --out ${CMAKE_CURRENT_BINARY_DIR}/exponent --lcm-url udpm://239.255.76.67:${exponent_port}?ttl=0)
