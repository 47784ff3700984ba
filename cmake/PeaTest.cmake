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


# A command whose exit code and output (stdout and stderr together, a CMake regex) are
# both checked, through pea_expect.cmake: ctest's pass-regex property alone
# ignores the exit code.
#   pea_expect_test(name EXIT 2 OUTPUT "regex" COMMAND cmd args... [LABELS l] [TIMEOUT s])
function(pea_expect_test name)
  # PARSE_ARGV keeps a ";" inside an argument (sh -c "a; b") one argument.
  cmake_parse_arguments(PARSE_ARGV 1 T "" "EXIT;OUTPUT;TIMEOUT" "COMMAND;LABELS")
  if(NOT DEFINED T_EXIT OR NOT DEFINED T_OUTPUT OR NOT T_COMMAND)
    message(FATAL_ERROR "pea_expect_test(${name}): EXIT, OUTPUT and COMMAND are required")
  endif()
  add_test(NAME ${name} COMMAND ${CMAKE_COMMAND} -DEXIT=${T_EXIT} "-DOUTPUT=${T_OUTPUT}"
    -P ${PROJECT_SOURCE_DIR}/cmake/pea_expect.cmake -- ${T_COMMAND})
  if(T_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${T_LABELS}")
  endif()
  if(T_TIMEOUT)
    set_tests_properties(${name} PROPERTIES TIMEOUT ${T_TIMEOUT})
  endif()
endfunction()
