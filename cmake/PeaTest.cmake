# Test helpers shared by every tests/<folder>/CMakeLists.txt (included by tests/).

# One cmocka executable per module, label unit; pea_test.h is in tests/.
#   pea_unit_test(name SOURCES a.c ... LIBS lib ... [TIMEOUT s])
function(pea_unit_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE ${T_LIBS} PkgConfig::CMOCKA ${MATH_LIBRARY})
  pea_warnings(${name})
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS unit)
  if(T_TIMEOUT)
    set_tests_properties(${name} PROPERTIES TIMEOUT ${T_TIMEOUT})
  endif()
endfunction()

