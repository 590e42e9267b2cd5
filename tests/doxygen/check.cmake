# Builds the API reference and fails on any Doxygen warning.
execute_process(COMMAND ${DOXYGEN} ${SOURCE_DIR}/docs/Doxyfile
  WORKING_DIRECTORY ${SOURCE_DIR}
  RESULT_VARIABLE result OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT result EQUAL 0)
  message(FATAL_ERROR "doxygen failed (${result}):\n${out}\n${err}")
endif()
string(STRIP "${err}" err)
if(NOT err STREQUAL "")
  message(FATAL_ERROR "doxygen warned:\n${err}")
endif()
message(STATUS "API reference built without warnings")
