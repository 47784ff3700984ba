# lcm-spy with our types jar decodes what the C nodes publish (a Java check).
if(PEA_TYPES_JAR)
  set(check_class ${CMAKE_CURRENT_BINARY_DIR}/SpyDecodeCheck.class)
  add_custom_command(OUTPUT ${check_class}
    COMMAND ${Java_JAVAC_EXECUTABLE} -nowarn -cp ${PEA_LCM_JAR}:${PEA_TYPES_JAR}
      -d ${CMAKE_CURRENT_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/SpyDecodeCheck.java
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/SpyDecodeCheck.java ${PEA_TYPES_JAR}
    COMMENT "javac SpyDecodeCheck")
  add_custom_target(spy_decode_check ALL DEPENDS ${check_class})
  # lcm-spy's classpath: lcm.jar and the chart jars beside it, then ours.
  get_filename_component(lcm_java_dir ${PEA_LCM_JAR} DIRECTORY)
  file(GLOB lcm_java_jars ${lcm_java_dir}/*.jar)
  list(JOIN lcm_java_jars ":" lcm_classpath)
  math(EXPR spy_port "${PEA_TEST_PORT_BASE} + 40")
  add_test(NAME spy_decodes_c_nodes COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/spy_decodes_c_nodes.sh
    ${PROJECT_BINARY_DIR} ${lcm_classpath}:${PEA_TYPES_JAR}:${CMAKE_CURRENT_BINARY_DIR} ${spy_port})
  set_tests_properties(spy_decodes_c_nodes PROPERTIES LABELS "integration;spy" TIMEOUT 120)
  # The same with 4 channels (a stepper's drive count), channel i's reference 0.1 s ahead.
  math(EXPR spy_port "${PEA_TEST_PORT_BASE} + 41")
  add_test(NAME spy_decodes_4_channels COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/spy_decodes_c_nodes.sh
    ${PROJECT_BINARY_DIR} ${lcm_classpath}:${PEA_TYPES_JAR}:${CMAKE_CURRENT_BINARY_DIR} ${spy_port} 4 0.1)
  set_tests_properties(spy_decodes_4_channels PROPERTIES LABELS "integration;spy" TIMEOUT 120)
endif()
