# bench/run_all.py's --write-doc (./hil bench --write-doc docs/performance.md).
add_test(NAME bench_write_doc COMMAND ${PEA_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/check_write_doc.py
  --source ${PROJECT_SOURCE_DIR} --out ${CMAKE_CURRENT_BINARY_DIR}/out)
set_tests_properties(bench_write_doc PROPERTIES LABELS unit)
