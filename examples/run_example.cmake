# SPDX-License-Identifier: BSD-3-Clause
# Runs an example program for its test: cmake -P run_example.cmake -- PROGRAM ARGS...
# Fails unless the program exits with EXPECTED_EXIT (default 0); echoes its output so that the test's
# PASS_REGULAR_EXPRESSION checks what it printed as well.
if(NOT DEFINED EXPECTED_EXIT)
  set(EXPECTED_EXIT 0)
endif()
set(command "")
set(after_dashes OFF)
math(EXPR last "${CMAKE_ARGC} - 1")
foreach(n RANGE ${last})
  if(after_dashes)
    list(APPEND command "${CMAKE_ARGV${n}}")
  elseif(CMAKE_ARGV${n} STREQUAL "--")
    set(after_dashes ON)
  endif()
endforeach()
execute_process(COMMAND ${command} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
message("${out}${err}")
if(NOT rc STREQUAL "${EXPECTED_EXIT}")
  message(FATAL_ERROR "${command}: exit status ${rc}, expected ${EXPECTED_EXIT}")
endif()
