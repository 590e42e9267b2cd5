# Every example is also registered as a test (with a short run), so examples cannot rot.
add_executable(bmpc_fit_function fit_function/main.cpp)
target_link_libraries(bmpc_fit_function PRIVATE bmpc::bmpc)
if(BMPC_BUILD_TESTS)
  add_test(NAME "example: fit_function" COMMAND bmpc_fit_function --steps 300)
  set_tests_properties("example: fit_function" PROPERTIES PASS_REGULAR_EXPRESSION "final test loss")
endif()
