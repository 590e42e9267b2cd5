# Every example is also registered as a test (with a short run), so examples cannot rot.
# The sanitizer build (BMPC_SANITIZE) leaves these out: their runs use the full
# planner, tens of minutes under the sanitizers; the library code they call has its
# own tests there. It keeps the MuJoCo tasks and their tests.
# They parse their command lines with CLI11 (Debian: libcli11-dev); without it they are
# left out, and the library and its tests build as before.
bmpc_find_optional(examples CLI11 CONFIG)
if(CLI11_FOUND)
  # CLI11 and command_line.hpp: every program's parsing and exit codes.
  add_library(bmpc_example_cli INTERFACE)
  target_include_directories(bmpc_example_cli INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(bmpc_example_cli INTERFACE CLI11::CLI11)
endif()
if(NOT BMPC_SANITIZE AND CLI11_FOUND)
add_executable(bmpc_fit_function fit_function/main.cpp)
target_link_libraries(bmpc_fit_function PRIVATE bmpc_example_cli bmpc::bmpc bmpc_build_options)
if(BMPC_BUILD_TESTS)
  add_test(NAME "example: fit_function" COMMAND bmpc_fit_function --steps 300)
  set_tests_properties("example: fit_function" PROPERTIES PASS_REGULAR_EXPRESSION "final test loss")
endif()

find_package(Threads REQUIRED)
add_executable(bmpc_point_mass point_mass/main.cpp)
target_link_libraries(bmpc_point_mass PRIVATE bmpc_example_cli bmpc::bmpc bmpc_build_options Threads::Threads)
if(BMPC_BUILD_TESTS)
  add_test(NAME "example: point_mass" COMMAND bmpc_point_mass --steps 600 --out ${CMAKE_CURRENT_BINARY_DIR}/point_mass_test)
  set_tests_properties("example: point_mass" PROPERTIES PASS_REGULAR_EXPRESSION "final evaluation")
  # The examples' exit code for a command line that is not valid is 2, as for bmpc-train.
  add_test(NAME "example: an option's value that is not valid exits with 2" COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:bmpc_point_mass>|--steps|ten" -DEXPECT_CODE=2 "-DEXPECT_ERROR=--steps: Value ten not in range"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/mujoco/tests/exit_code.cmake)
endif()

# The point-mass example's sizes, shared with the deploy example.
target_include_directories(bmpc_point_mass PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})

add_executable(bmpc_online online/main.cpp)
target_include_directories(bmpc_online PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(bmpc_online PRIVATE bmpc_example_cli bmpc::bmpc bmpc_build_options Threads::Threads)

add_executable(bmpc_deploy deploy/main.cpp)
target_include_directories(bmpc_deploy PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(bmpc_deploy PRIVATE bmpc_example_cli bmpc::bmpc bmpc_build_options Threads::Threads)

add_executable(bmpc_custom_env custom_env/main.cpp)
target_link_libraries(bmpc_custom_env PRIVATE bmpc_example_cli bmpc::bmpc bmpc_build_options Threads::Threads)

add_executable(bmpc_hand_model hand_model/main.cpp)
target_link_libraries(bmpc_hand_model PRIVATE bmpc_example_cli bmpc::bmpc bmpc_build_options Threads::Threads)

if(BMPC_BUILD_TESTS)
  add_test(NAME "example: deploy" COMMAND bmpc_deploy --policy-steps 500 --planner-steps 20 --threads 1 --episodes 1)
  set_tests_properties("example: deploy" PROPERTIES PASS_REGULAR_EXPRESSION
    "network policy .*median.*MPC planner, full .*median.*MPC planner, [0-9.]+ ms .*MPPI iterations mean.*returns over 1 episodes")
  # 700 steps at 4 ms: the seed phase, the pretraining and 200 steps of learning beside the actor.
  add_test(NAME "example: online" COMMAND bmpc_online --steps 700 --period-ms 4 --out ${CMAKE_CURRENT_BINARY_DIR}/online_test)
  set_tests_properties("example: online" PROPERTIES PASS_REGULAR_EXPRESSION
    "control loop: period p50 [0-9.]+ ms.*learner: [0-9]+ updates.*update-to-data ratio [0-9.]+.*final evaluation")
  add_test(NAME "example: hand_model" COMMAND bmpc_hand_model --steps 60)
  set_tests_properties("example: hand_model" PROPERTIES PASS_REGULAR_EXPRESSION "discounted cost: MPPI [0-9.]+, clipped LQR")
  add_test(NAME "example: custom_env" COMMAND bmpc_custom_env --steps 600 --light --out ${CMAKE_CURRENT_BINARY_DIR}/custom_env_test)
  set_tests_properties("example: custom_env" PROPERTIES PASS_REGULAR_EXPRESSION "network policy on a new set point")
endif()

endif()

bmpc_label_folder_tests(example)

# DeepMind Control tasks in MuJoCo, and the bmpc-train / bmpc-eval programs.
option(BMPC_BUILD_MUJOCO "Build the MuJoCo tasks and bmpc-train / bmpc-eval (needs libmujoco-dev)" ON)
if(BMPC_BUILD_MUJOCO)
  bmpc_find_optional(mujoco mujoco 2.2 CONFIG)
endif()
if(BMPC_BUILD_MUJOCO AND mujoco_FOUND)
  add_subdirectory(mujoco)
endif()
