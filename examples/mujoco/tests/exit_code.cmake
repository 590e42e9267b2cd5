# Runs COMMAND (its arguments separated by |) and checks its exit code (EXPECT_CODE) and
# that its standard error contains EXPECT_ERROR.
string(REPLACE "|" ";" command "${COMMAND}")
execute_process(COMMAND ${command} RESULT_VARIABLE code ERROR_VARIABLE err OUTPUT_QUIET)
if(NOT code STREQUAL "${EXPECT_CODE}")
  message(FATAL_ERROR "exit code ${code}, expected ${EXPECT_CODE}; stderr: ${err}")
endif()
string(FIND "${err}" "${EXPECT_ERROR}" at)
if(at EQUAL -1)
  message(FATAL_ERROR "stderr lacks '${EXPECT_ERROR}': ${err}")
endif()
