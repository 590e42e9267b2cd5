# Builds the API reference into OUTPUT (a folder of the build tree) and fails on any
# Doxygen warning. The project's Doxyfile is read from the source tree; only the output
# folder is overridden, so nothing is written outside the build folder.
file(READ ${SOURCE_DIR}/docs/Doxyfile doxyfile)
file(MAKE_DIRECTORY ${OUTPUT})
file(WRITE ${OUTPUT}/Doxyfile "${doxyfile}\nOUTPUT_DIRECTORY = ${OUTPUT}\n")
execute_process(COMMAND ${DOXYGEN} ${OUTPUT}/Doxyfile
  WORKING_DIRECTORY ${SOURCE_DIR}
  RESULT_VARIABLE result OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT result EQUAL 0)
  message(FATAL_ERROR "doxygen failed (${result}):\n${out}\n${err}")
endif()
string(STRIP "${err}" err)
if(NOT err STREQUAL "")
  message(FATAL_ERROR "doxygen warned:\n${err}")
endif()
if(NOT EXISTS ${OUTPUT}/html/index.html)
  message(FATAL_ERROR "doxygen wrote no ${OUTPUT}/html/index.html")
endif()
message(STATUS "API reference built without warnings in ${OUTPUT}/html")
