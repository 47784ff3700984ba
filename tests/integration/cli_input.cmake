# (No ";" in a command: cli_test's ARGN would split it; sh -c scripts use newlines.)
# Input that used to pass silently (issue 18 A): each case is refused with its exit
# code and a message that says where (file:line or the option) and why. Included by
# tests/integration/CMakeLists.txt after cli_test. --print-config makes a node stop
# after reading its configuration, so a case the old code accepted fails at once.
set(input ${CMAKE_CURRENT_SOURCE_DIR}/input)
set(plant $<TARGET_FILE:plant_sim>)
set(ctl $<TARGET_FILE:controller>)

# Config files: an unknown section, a key set twice, a NUL byte (file:line each).
cli_test(cli_unknown_section_plant 2 "misspelled_section.ini:5: unknown section \\[sensors\\]; the sections are: plant"
  ${plant} --config ${input}/misspelled_section.ini --print-config)
cli_test(cli_unknown_section_controller 2 "misspelled_controller.ini:4: unknown section \\[controler\\]"
  ${ctl} --config ${input}/misspelled_controller.ini --print-config)
cli_test(cli_unknown_section_bridge 2 "misspelled_section.ini:5: unknown section \\[sensors\\]"
  $<TARGET_FILE:daq_bridge> --config ${input}/misspelled_section.ini --check-config)
cli_test(cli_duplicate_key 2 "duplicate_key.ini:6: \\[controller\\] kp_V_per_m is set twice \\(first on line 2\\)"
  ${plant} --config ${input}/duplicate_key.ini --print-config)
cli_test(cli_nul_byte 2 "nul.ini:3: a NUL byte" sh -c
  "printf '[run]\\nduration_s = 1\\n\\000[sensors]\\n' > '${CMAKE_CURRENT_BINARY_DIR}/nul.ini' && ${plant} --config '${CMAKE_CURRENT_BINARY_DIR}/nul.ini' --print-config")

# The command line wins over --config, whatever the order.
cli_test(cli_command_line_wins_over_config 0 "command_timeout_s = 0.1\ncommand_timeout_action = zero\n"
  ${plant} --on-command-timeout zero --command-timeout-s 0.1 --config ${input}/hold.ini --print-config)

# Errors found after loading name the file:line (or the option) that set the value.
cli_test(cli_semantic_error_has_file_line 2
  "min_above_max.ini:3: invalid plant configuration: \\[amplifier\\] min_V must be below max_V"
  ${plant} --config ${input}/min_above_max.ini --print-config)
cli_test(cli_semantic_error_names_the_option 2
  "shorter than one sample.*\\[run\\] duration_s: command line \\(--duration-s\\); \\[plant\\] sample_period_s: [^ ]*slow_plant.ini:2"
  ${plant} --config ${input}/slow_plant.ini --duration-s 0.001 --print-config)

# Absurd periods and durations: refused with their range.
cli_test(cli_duration_out_of_range 2 "--duration-s 1e300: \\[run\\] duration_s: 1e\\+300 is out of range: must be in \\[1e-06, 1e\\+06\\] s"
  ${plant} --duration-s 1e300 --print-config)
cli_test(cli_plant_period_out_of_range 2 "tiny_period_plant.ini:2: \\[plant\\] sample_period_s: 1e-300 is out of range: must be in \\[1e-06, 1\\] s"
  ${plant} --config ${input}/tiny_period_plant.ini --print-config)
cli_test(cli_controller_period_out_of_range 2 "tiny_period_controller.ini:2: \\[controller\\] sample_period_s: 1e-300 is out of range"
  ${ctl} --config ${input}/tiny_period_controller.ini --print-config)
cli_test(cli_logger_status_period_out_of_range 2 "--status-period-s: expected a number in \\[0.001, 3600\\] s, got '1e-300'"
  $<TARGET_FILE:logger> --status-period-s 1e-300 -o ${CMAKE_CURRENT_BINARY_DIR}/never.lcmlog)

# A channel prefix that would make PREFIX + CONTROLLER_STATUS longer than LCM's 63 bytes.
cli_test(cli_channel_prefix_too_long 2 "--channel-prefix: 'RIG0123456789_0123456789_0123456789_0123456789_' is 47 characters, at most 46"
  ${ctl} --channel-prefix RIG0123456789_0123456789_0123456789_0123456789_ --print-config)

# Bouc-Wen parameters whose loop folds back (beta + gamma < 0): plant, feedforward, fit.
cli_test(cli_plant_refuses_folding_bouc_wen 2
  "invalid plant configuration: \\[hysteresis\\] Bouc-Wen: beta_per_V \\+ gamma_per_V = -0.0155 must be > 0.*\\(set at \\[hysteresis\\] beta_per_V: [^ ]*folding_bouc_wen.ini:4; \\[hysteresis\\] gamma_per_V: [^ ]*folding_bouc_wen.ini:5\\)"
  ${plant} --config ${input}/folding_bouc_wen.ini --print-config)
cli_test(cli_feedforward_refuses_folding_bouc_wen 2
  "folding_params.ini: \\[hysteresis\\] beta_per_V \\+ gamma_per_V = -0.0155 must be > 0"
  ${ctl} --config ${input}/ff_folding.ini --print-config)
# A Bouc-Wen fit made for one amplification, inverted with another: the voltages
# would be 11.5 times too large (the run clamped at 150 V): refused at start.
cli_test(cli_feedforward_refuses_amplification_mismatch 2
  "ff_amplification_params.ini:10: the fit assumed amplification 11.5 but \\[feedforward\\] amplification is 1: the inverse's voltages would be 11.5 times too large"
  ${ctl} --config ${input}/ff_amplification.ini --print-config)
cli_test(cli_feedforward_takes_matching_amplification 0 "amplification = 11.5"
  ${ctl} --config ${input}/ff_amplification.ini --config ${input}/ff_amplification_fit.ini --print-config)
set(fold ${CMAKE_CURRENT_BINARY_DIR}/folding)
cli_test(cli_identify_refuses_folding_fit 1
  "the fit gives beta_per_V \\+ gamma_per_V = -0.00[0-9]+ must be > 0.*folding.ini is not written" sh -c
  "${PEA_PYTHON} ${input}/folding_bouc_wen_data.py ${fold}.csv && rm -f ${fold}.ini && $<TARGET_FILE:pea_identify> --model bouc-wen --csv ${fold}.csv --out ${fold}.ini\nrc=$?\ntest ! -e ${fold}.ini || rc=9\nexit $rc")
# A logger that accepted the option would record until killed.
set_tests_properties(cli_logger_status_period_out_of_range PROPERTIES TIMEOUT 20)

# ./hil run: a missing actuator or experiment, named or given as a path, says which.
cli_test(cli_hil_run_missing_actuator_path 2 "^run: no actuator file '/abs/path.ini'\n$"
  ${PROJECT_SOURCE_DIR}/hil run seed000_pi_demo --actuator /abs/path.ini)
cli_test(cli_hil_run_unknown_actuator_name 2 "^run: no actuator 'apa231': not a file, and not one of config/actuators/: apa230l p611_1s pk4fyc2\n$"
  ${PROJECT_SOURCE_DIR}/hil run seed000_pi_demo --actuator apa231)

# ./hil identify: an --out in no folder, and a misspelled pea_identify option, are
# refused before the log is read or the CSV written (no Python traceback).
set(identify_from_log "${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/identify_from_log.py --identify $<TARGET_FILE:pea_identify> --model bouc-wen --log ${out}/loop.lcmlog")
cli_test(cli_identify_out_in_no_folder 2 "identify_from_log.py: error: cannot write /nodir/x.ini: no folder /nodir\n$"
  sh -c "${identify_from_log} --out /nodir/x.ini")
cli_test(cli_identify_misspelled_option_before_work 2 "unrecognized option '--amplifcation'.*bad option or value \\(--amplifcation\\)\n$"
  sh -c "rm -f ${out}/misspelled.csv\n${identify_from_log} --out ${out}/misspelled.ini --amplifcation 3\nrc=$?\ntest ! -e ${out}/misspelled.csv || rc=9\nexit $rc")
set_tests_properties(cli_identify_out_in_no_folder cli_identify_misspelled_option_before_work
  PROPERTIES FIXTURES_REQUIRED loop_log)

# A bad LCM URL is one line that says so, in the C nodes (option and LCM_DEFAULT_URL)
# and in the Python tools, not an LCM error with a multicast-route hint.
cli_test(cli_bad_lcm_url_option 2 "^--lcm-url: bad LCM URL 'udpm://239.255.76.67:99999': port '99999' is not in 1..65535\n$"
  ${ctl} --lcm-url udpm://239.255.76.67:99999)
cli_test(cli_bad_lcm_url_environment 2 "^plant_sim: bad LCM URL 'udpm://239.255.76.67:99999' \\(LCM_DEFAULT_URL\\): port '99999' is not in 1..65535\n$"
  env LCM_DEFAULT_URL=udpm://239.255.76.67:99999 ${plant} --insecure)
cli_test(cli_bad_lcm_url_python 2 "error: argument --lcm-url: bad LCM URL 'udpm://239.255.76.67:99999': port '99999' is not in 1..65535\n$"
  ${PEA_PYTHON} ${PROJECT_SOURCE_DIR}/tools/run_loop.py --build ${PROJECT_BINARY_DIR} --log ${out}/never.lcmlog
  --lcm-url udpm://239.255.76.67:99999)
