# Runs plot_run.py and checks a PNG came out (signature bytes, non-trivial size).
file(REMOVE ${PNG})
execute_process(COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${PYTHONPATH} ${PY} ${SCRIPT} ${LOG} -o ${PNG}
  RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "plot_run.py failed: ${rc}")
endif()
file(READ ${PNG} head LIMIT 8 HEX)
file(SIZE ${PNG} size)
if(NOT head STREQUAL "89504e470d0a1a0a" OR size LESS 20000)
  message(FATAL_ERROR "${PNG} is not a plausible PNG (header ${head}, ${size} bytes)")
endif()
message(STATUS "PNG ${PNG}: ${size} bytes")
