# MuJoCo re-creations of DeepMind Control tasks, and the bmpc-train / bmpc-eval programs.

# mujoco and CLI11 are found by examples/CMakeLists.txt.
find_package(Threads REQUIRED)

# The tasks: plain code compiled once, no agent inside, and portable (no -march=native),
# so that it also runs under valgrind.
add_library(bmpc_dmc STATIC
  dmc/physics.cpp
  tasks/registry.cpp
  tasks/pendulum.cpp
  tasks/cartpole.cpp
  tasks/acrobot.cpp
  tasks/reacher.cpp
  tasks/finger.cpp
  tasks/cup.cpp
  tasks/cheetah.cpp
  tasks/walker.cpp
  tasks/hopper.cpp
  tasks/humanoid.cpp)
target_include_directories(bmpc_dmc PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(bmpc_dmc PUBLIC bmpc::bmpc mujoco::mujoco)
target_compile_options(bmpc_dmc PRIVATE -Wall -Wextra -Wpedantic)
target_compile_definitions(bmpc_dmc PRIVATE BMPC_MUJOCO_SOURCE_MODELS="${CMAKE_CURRENT_SOURCE_DIR}/models")

# Headless rendering of the tasks, PNG files and videos (docs/video.md): EGL (Mesa's
# surfaceless platform renders without X or a GPU) and zlib for PNG. Not in the
# sanitizer build: Mesa's own allocations would trip LeakSanitizer. BMPC_HAVE_RENDER
# tells the code that links it.
option(BMPC_RENDER "Build the headless rendering of the MuJoCo tasks (needs EGL, Mesa and zlib)" ON)
if(BMPC_RENDER AND NOT BMPC_SANITIZE)
  bmpc_find_optional(render OpenGL COMPONENTS EGL)
  bmpc_find_optional(render ZLIB)
  if(TARGET OpenGL::EGL AND ZLIB_FOUND)
    add_library(bmpc_dmc_render STATIC render/renderer.cpp render/image.cpp render/video.cpp)
    # zlib public: the tests decode the PNG files with it.
    target_link_libraries(bmpc_dmc_render PUBLIC bmpc_dmc ZLIB::ZLIB PRIVATE OpenGL::EGL)
    target_compile_options(bmpc_dmc_render PRIVATE -Wall -Wextra -Wpedantic)
    target_compile_definitions(bmpc_dmc_render PUBLIC BMPC_HAVE_RENDER=1)
  endif()
endif()

# One agent per observation/action size and preset, each in its own translation unit
# (an agent instantiation is the expensive part of the build). Task sizes share agents.
set(BMPC_DMC_PRESETS "cpu;small;1m;5m" CACHE STRING "Model presets compiled into bmpc-train/bmpc-eval")
set(BMPC_DMC_SIZES "3x1;5x1;6x1;6x2;9x2;8x2;17x6;24x6;15x4;67x21" CACHE STRING
  "Observation x action sizes compiled into bmpc-train/bmpc-eval (all tasks by default)")
# Recipes (docs/recipes.md) compiled in, one agent each, of the shape bmpc::recipe_dims
# gives; a recipe runs on any compiled agent of its shape, so of two recipes with one
# shape (tdmpc2 and variant3, variant1 and variant2) listing one serves both.
set(BMPC_DMC_RECIPES "bmpc;tdmpc2" CACHE STRING
  "Recipes compiled into bmpc-train/bmpc-eval (any of bmpc, tdmpc2, variant1, variant2, variant3, variant3_released)")
# Without any agent size (the sanitizer build tests the tasks alone) or without CLI11
# there are no programs.
if(BMPC_DMC_SIZES STREQUAL "" OR NOT CLI11_FOUND)
  message(STATUS "bmpc: the MuJoCo tasks without bmpc-train and bmpc-eval (BMPC_DMC_SIZES empty or no CLI11)")
  return()
endif()

set(dmc_known_recipes bmpc tdmpc2 variant1 variant2 variant3 variant3_released)
foreach(recipe IN LISTS BMPC_DMC_RECIPES)
  if(NOT recipe IN_LIST dmc_known_recipes)
    message(FATAL_ERROR "BMPC_DMC_RECIPES: unknown recipe '${recipe}' (known: bmpc, tdmpc2, variant1, variant2, variant3, variant3_released)")
  endif()
endforeach()
set(dmc_dims_cpu "bmpc::PresetCpu")
set(dmc_dims_small "bmpc::PresetSmall")
set(dmc_dims_1m "bmpc::Preset1M")
set(dmc_dims_5m "bmpc::Preset5M")
set(instance_sources)
set(DECLARATIONS "")
set(ENTRIES "")
foreach(size IN LISTS BMPC_DMC_SIZES)
  string(REPLACE "x" ";" parts ${size})
  list(GET parts 0 OBS)
  list(GET parts 1 ACT)
  foreach(PRESET IN LISTS BMPC_DMC_PRESETS)
    if(NOT DEFINED dmc_dims_${PRESET})
      message(FATAL_ERROR "BMPC_DMC_PRESETS: unknown preset '${PRESET}' (known: cpu, small, 1m, 5m)")
    endif()
    set(DIMS ${dmc_dims_${PRESET}})
    set(PRESET_ID ${PRESET})
    if(PRESET MATCHES "^[0-9]")
      set(PRESET_ID "p${PRESET}")
    endif()
    foreach(RECIPE IN LISTS BMPC_DMC_RECIPES)
      set(tu ${CMAKE_CURRENT_BINARY_DIR}/instances/agent_${OBS}x${ACT}_${PRESET}_${RECIPE}.cpp)
      configure_file(programs/instance.cpp.in ${tu} @ONLY)
      list(APPEND instance_sources ${tu})
      string(APPEND DECLARATIONS "Instance instance_${OBS}x${ACT}_${PRESET_ID}_${RECIPE}();\n")
      string(APPEND ENTRIES "instance_${OBS}x${ACT}_${PRESET_ID}_${RECIPE}(), ")
    endforeach()
  endforeach()
endforeach()
configure_file(programs/instances.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/instances/instances.cpp @ONLY)

add_library(bmpc_dmc_agents STATIC ${instance_sources} ${CMAKE_CURRENT_BINARY_DIR}/instances/instances.cpp
  programs/recording.cpp)
target_link_libraries(bmpc_dmc_agents PUBLIC bmpc_dmc bmpc_build_options Threads::Threads)
if(TARGET bmpc_dmc_render)
  target_link_libraries(bmpc_dmc_agents PUBLIC bmpc_dmc_render)  # video in bmpc-eval and bmpc-train
endif()

add_executable(bmpc-train programs/train_main.cpp)
target_link_libraries(bmpc-train PRIVATE bmpc_dmc_agents bmpc_example_cli)
if(TARGET bmpc_mpi)
  target_link_libraries(bmpc-train PRIVATE bmpc_mpi)  # --mpi (docs/distributed.md)
endif()
add_executable(bmpc-eval programs/eval_main.cpp)
target_link_libraries(bmpc-eval PRIVATE bmpc_dmc_agents bmpc_example_cli)

if(BMPC_INSTALL)
  install(TARGETS bmpc-train bmpc-eval RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT examples)
  install(DIRECTORY models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/bmpc/mujoco COMPONENT examples)
  install(PROGRAMS plot_curves.py DESTINATION ${CMAKE_INSTALL_BINDIR} RENAME bmpc-plot COMPONENT examples)
endif()

if(BMPC_BUILD_TESTS AND "3x1" IN_LIST BMPC_DMC_SIZES AND "cpu" IN_LIST BMPC_DMC_PRESETS)
  # A short pendulum run through both programs: train, resume, evaluate, plot. A run
  # ends and stops at episode ends (pendulum: 500 agent steps); the first run stops
  # after the seed phase and its pretraining, the resume trains one episode.
  set(run_dir ${CMAKE_CURRENT_BINARY_DIR}/program_test)
  # A light planner and batch (the settings on the command line): the programs' paths
  # in seconds; the spec's settings are the default and are tested in the library's tests.
  set(light --planner.num_samples 64 --planner.num_elites 8 --planner.num_pi_trajs 4 --planner.iterations 2
    --batch_size 32 --reanalyze_batch_size 4)
  string(REPLACE ";" " " light_text "${light}")
  set(tdmpc2_run ${run_dir}_tdmpc2/out/pendulum-swingup-tdmpc2-cpu-s1)  # bmpc-train's default folder
  # Fresh folders: a resume continues whatever metrics.csv its folder holds.
  add_test(NAME "bmpc-train: fresh folders" COMMAND ${CMAKE_COMMAND} -E rm -rf ${run_dir} ${run_dir}_resumed
    ${run_dir}_tdmpc2)
  set_tests_properties("bmpc-train: fresh folders" PROPERTIES FIXTURES_SETUP dmc_folders)
  add_test(NAME "bmpc-train: short run" COMMAND bmpc-train --task pendulum-swingup --preset cpu --threads 1 ${light}
    --steps 1000 --stop-at 500 --seed-steps 500 --eval-every 500 --eval-episodes 1 --out ${run_dir})
  set_tests_properties("bmpc-train: short run" PROPERTIES FIXTURES_SETUP dmc_run FIXTURES_REQUIRED dmc_folders
    PASS_REGULAR_EXPRESSION "stopped at step 500 of 1000; continue with --resume")
  add_test(NAME "bmpc-train: resume" COMMAND bmpc-train --task pendulum-swingup --preset cpu --threads 1 ${light}
    --steps 1000 --seed-steps 500 --eval-every 500 --eval-episodes 1 --out ${run_dir}_resumed
    --resume ${run_dir}/checkpoint.bin)
  set_tests_properties("bmpc-train: resume" PROPERTIES FIXTURES_REQUIRED dmc_run FIXTURES_SETUP dmc_resumed
    PASS_REGULAR_EXPRESSION "step 1000/1000.*final evaluation: MPC policy [0-9.]+ ± [0-9.]+, network policy")
  add_test(NAME "bmpc-eval: checkpoint" COMMAND bmpc-eval ${run_dir}/checkpoint.bin --episodes 1 --threads 1)
  set_tests_properties("bmpc-eval: checkpoint" PROPERTIES FIXTURES_REQUIRED dmc_run
    PASS_REGULAR_EXPRESSION "at step 500 \\(pendulum-swingup, preset cpu, fp32\\): 1 episodes per policy.*MPC policy: returns [0-9.]+.*MPC policy: mean [0-9.]+, std 0.0, 95% CI \\[[0-9.]+, [0-9.]+\\] over 1 episodes.*network policy: mean [0-9.]+")
  # Two episodes of the network policy into JSON and into CSV, checked by Python's parsers.
  add_test(NAME "bmpc-eval: returns as JSON and CSV" COMMAND bash -c
    "$<TARGET_FILE:bmpc-eval> ${run_dir}/checkpoint.bin --episodes 2 --policy network --threads 1 --out ${run_dir}/eval.json && $<TARGET_FILE:bmpc-eval> ${run_dir}/checkpoint.bin --episodes 2 --policy mpc --threads 1 --out ${run_dir}/eval.csv && python3 -c \"import csv, json; j = json.load(open('${run_dir}/eval.json')); n = j['policies']['network']; assert j['task'] == 'pendulum-swingup' and j['step'] == 500 and len(n['returns']) == 2 and n['ci95'][0] <= n['mean'] <= n['ci95'][1] and 'mpc' not in j['policies'] and j['precision'] == 'fp32'; rows = list(csv.DictReader(open('${run_dir}/eval.csv'))); assert [r['policy'] for r in rows] == ['mpc', 'mpc'] and [r['episode'] for r in rows] == ['0', '1']; print('PASS')\"")
  set_tests_properties("bmpc-eval: returns as JSON and CSV" PROPERTIES FIXTURES_REQUIRED dmc_run PASS_REGULAR_EXPRESSION "PASS")
  # Both policies with bf16 products (the emulated or the AVX512-BF16 kernel, whichever this CPU
  # takes), and the fp32 and bf16 plans compared at each of the episode's 500 steps.
  add_test(NAME "bmpc-eval: both policies in bf16" COMMAND bash -c
    "$<TARGET_FILE:bmpc-eval> ${run_dir}/checkpoint.bin --episodes 1 --threads 1 --precision bf16 --bf16-agreement --out ${run_dir}/eval-bf16.json && python3 -c \"import json, math; j = json.load(open('${run_dir}/eval-bf16.json')); a = j['bf16_agreement']; assert j['precision'] == 'bf16' and all(math.isfinite(p['mean']) for p in j['policies'].values()) and len(j['policies']) == 2; assert a['steps'] == 500 and 0 <= a['close'] <= 500 and 0 <= a['mean_largest_action_difference'] <= 2 and a['mean_relative_value_difference'] >= 0; print('PASS')\"")
  set_tests_properties("bmpc-eval: both policies in bf16" PROPERTIES FIXTURES_REQUIRED dmc_run PASS_REGULAR_EXPRESSION "PASS")
  add_test(NAME "bmpc-eval: checkpoint of another task" COMMAND bmpc-eval ${run_dir}/checkpoint.bin
    --task acrobot-swingup --preset cpu)
  set_tests_properties("bmpc-eval: checkpoint of another task" PROPERTIES FIXTURES_REQUIRED dmc_run
    PASS_REGULAR_EXPRESSION "error: .*(is not compiled for acrobot-swingup|holds an agent of)")
  add_test(NAME "bmpc-train: SIGTERM stops at an episode end with a checkpoint"
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/stop_on_signal.sh $<TARGET_FILE:bmpc-train> ${run_dir}_signal)
  set_tests_properties("bmpc-train: SIGTERM stops at an episode end with a checkpoint" PROPERTIES
    PASS_REGULAR_EXPRESSION "PASS")
  add_test(NAME "bmpc-train: a config.toml replays its run"
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/config_replay.sh $<TARGET_FILE:bmpc-train> ${run_dir}_config ${light})
  set_tests_properties("bmpc-train: a config.toml replays its run" PROPERTIES PASS_REGULAR_EXPRESSION "PASS")
  add_test(NAME "bmpc-train: --help lists every setting with its default" COMMAND bmpc-train --help)
  set_tests_properties("bmpc-train: --help lists every setting with its default" PROPERTIES PASS_REGULAR_EXPRESSION
    "--config.*--version.*--model.discount=-1.0.*--learner.lr=3e-04.*--planner.num_samples=512.*--batch_size=256.*--trainer.export_policy=true")
  # Exit code 2: a command line that is not valid (a value, or a combination the
  # configuration's validation rejects).
  add_test(NAME "bmpc-train: a setting's value that is not valid" COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:bmpc-train>|--task|pendulum-swingup|--learner.value_target|q_max" -DEXPECT_CODE=2
    "-DEXPECT_ERROR=error: the command line: 'agent.learner.value_target = \"q_max\"' is not a valid value"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/tests/exit_code.cmake)
  add_test(NAME "bmpc-train: an impossible combination is rejected with its reason" COMMAND ${CMAKE_COMMAND}
    "-DCOMMAND=$<TARGET_FILE:bmpc-train>|--task|pendulum-swingup|--planner.num_elites|1000" -DEXPECT_CODE=2
    "-DEXPECT_ERROR=error: MppiConfig: num_elites (1000) must not exceed num_samples (512)"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/tests/exit_code.cmake)
  # Two seeds side by side, then the same command again: both runs are complete and skipped.
  add_test(NAME "sweep.sh: two seeds side by side, resumable" COMMAND bash -c
    "export BMPC_SWEEP_TRAIN=$<TARGET_FILE:bmpc-train> && rm -rf ${run_dir}_sweep && for i in 1 2; do bash ${PROJECT_SOURCE_DIR}/scripts/sweep.sh --task pendulum-swingup --seeds 1-2 --parallel 2 --steps 500 --out ${run_dir}_sweep -- --seed-steps 500 --eval-episodes 1 --eval-every 500 ${light_text} || exit 1; done && test -f ${run_dir}_sweep/pendulum-swingup-bmpc-cpu-s2/checkpoint.bin && grep -q 'this run of 500 steps is complete' ${run_dir}_sweep/pendulum-swingup-bmpc-cpu-s1.log && grep -q 'this run of 500 steps is complete' ${run_dir}_sweep/pendulum-swingup-bmpc-cpu-s2.log && echo PASS")
  set_tests_properties("sweep.sh: two seeds side by side, resumable" PROPERTIES PASS_REGULAR_EXPRESSION "PASS"
    FIXTURES_SETUP dmc_sweep)
  add_test(NAME "sweep.sh: a SIGTERM stops its runs with a checkpoint"
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/sweep_stop.sh ${PROJECT_SOURCE_DIR}/scripts/sweep.sh
      $<TARGET_FILE:bmpc-train> ${run_dir}_sweep_stop)
  set_tests_properties("sweep.sh: a SIGTERM stops its runs with a checkpoint" PROPERTIES PASS_REGULAR_EXPRESSION "PASS")
  if(TARGET bmpc_mpi)
    # One agent on 2 processes, twice, and stopped and resumed: identical files; the
    # ranks' weights are checked equal at the start, at every resume and every 200 updates.
    add_test(NAME "bmpc-train --mpi: 2 processes, deterministic, resumable, the same weights on both"
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/mpi_runs.sh "${MPIEXEC_EXECUTABLE}" $<TARGET_FILE:bmpc-train>
        $<TARGET_FILE:bmpc-eval> ${run_dir}_mpi ${light} --weight_check_every 200)
    set_tests_properties("bmpc-train --mpi: 2 processes, deterministic, resumable, the same weights on both" PROPERTIES
      PASS_REGULAR_EXPRESSION "PASS" PROCESSORS 2 LABELS "mujoco;mpi"
      ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMPI_MCA_rmaps_base_oversubscribe=1")
  endif()
  add_test(NAME "bmpc-train: --version" COMMAND bmpc-train --version)
  set_tests_properties("bmpc-train: --version" PROPERTIES PASS_REGULAR_EXPRESSION "^bmpc ${PROJECT_VERSION}")
  # The later --task wins (scripts pass defaults that callers override).
  add_test(NAME "bmpc-train: unknown task lists the known ones" COMMAND bmpc-train --task pendulum-swingup
    --task cartpole-juggle)
  set_tests_properties("bmpc-train: unknown task lists the known ones" PROPERTIES
    PASS_REGULAR_EXPRESSION "error: unknown task 'cartpole-juggle'; known tasks: pendulum-swingup, .*hopper-hop")
  add_test(NAME "bmpc-train: preset not compiled says how to build it" COMMAND bmpc-train --task pendulum-swingup
    --preset 5m)
  set_tests_properties("bmpc-train: preset not compiled says how to build it" PROPERTIES PASS_REGULAR_EXPRESSION
    "error: preset '5m' is not compiled for pendulum-swingup with the recipe bmpc; compiled: cpu. Build it with: cmake -S . -B build -DBMPC_DMC_PRESETS=5m -DBMPC_DMC_SIZES=3x1 -DBMPC_DMC_RECIPES=bmpc")
  add_test(NAME "bmpc-train: unknown preset" COMMAND bmpc-train --task pendulum-swingup --preset 7m)
  set_tests_properties("bmpc-train: unknown preset" PROPERTIES
    PASS_REGULAR_EXPRESSION "error: unknown preset '7m'; presets: cpu, small, 1m, 5m")
  add_test(NAME "bmpc-train: unknown recipe lists the known ones" COMMAND bmpc-train --task pendulum-swingup
    --recipe tdmpc3)
  set_tests_properties("bmpc-train: unknown recipe lists the known ones" PROPERTIES
    PASS_REGULAR_EXPRESSION "error: unknown recipe 'tdmpc3'; known recipes: bmpc, tdmpc2, variant1, .*variant3_released")
  if("tdmpc2" IN_LIST BMPC_DMC_RECIPES)
    # The TD-MPC2 recipe through the program, into the default folder
    # out/<task>-<recipe>-<preset>-s<seed>, and its checkpoint through bmpc-eval.
    add_test(NAME "bmpc-train: the tdmpc2 recipe" COMMAND bash -c "mkdir -p ${run_dir}_tdmpc2 && cd ${run_dir}_tdmpc2 && exec $<TARGET_FILE:bmpc-train> --task pendulum-swingup --preset cpu --recipe tdmpc2 --threads 1 ${light_text} --steps 1000 --seed-steps 500 --eval-every 1000 --eval-episodes 1")
    set_tests_properties("bmpc-train: the tdmpc2 recipe" PROPERTIES FIXTURES_SETUP dmc_tdmpc2 FIXTURES_REQUIRED dmc_folders
      PASS_REGULAR_EXPRESSION "tdmpc2 on pendulum-swingup.*final evaluation: MPC policy.*metrics: out/pendulum-swingup-tdmpc2-cpu-s1/metrics.csv")
    add_test(NAME "bmpc-eval: a tdmpc2 checkpoint" COMMAND bmpc-eval ${tdmpc2_run}/checkpoint.bin --episodes 1
      --threads 1)
    set_tests_properties("bmpc-eval: a tdmpc2 checkpoint" PROPERTIES FIXTURES_REQUIRED dmc_tdmpc2
      PASS_REGULAR_EXPRESSION "at step 1000 .*MPC policy: mean")
  endif()
  bmpc_find_program(plots SYSTEM_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(SYSTEM_PYTHON3)
    execute_process(COMMAND ${SYSTEM_PYTHON3} -c "import matplotlib" RESULT_VARIABLE no_matplotlib OUTPUT_QUIET ERROR_QUIET)
    if(no_matplotlib)
      bmpc_part_missing(plots "Python's matplotlib")
      unset(SYSTEM_PYTHON3 CACHE)
    endif()
  endif()
  if(TARGET bmpc_dmc_render)
    bmpc_find_program(video FFPROBE ffprobe)
  endif()
  if(TARGET bmpc_dmc_render AND FFPROBE AND SYSTEM_PYTHON3)
    # Headless video of a checkpoint's episode: 500 steps and the reset give 501 frames;
    # the filmstrip holds 6 frames of 64 px with 4 px gaps.
    set(count_frames ${FFPROBE} -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames,width,height -of csv=p=0)
    string(REPLACE ";" " " count_frames_text "${count_frames}")
    add_test(NAME "bmpc-eval: a video and a filmstrip of an episode, headless" COMMAND bash -c
      "rm -rf ${run_dir}_video && $<TARGET_FILE:bmpc-eval> ${run_dir}/checkpoint.bin --episodes 1 --policy network --threads 1 --video ${run_dir}_video --filmstrip ${run_dir}_video/strip.png --width 64 --height 64 && test \"$(${count_frames_text} ${run_dir}_video/network-episode0.mp4)\" = 64,64,501 && ${SYSTEM_PYTHON3} -c \"import struct; b = open('${run_dir}_video/strip.png', 'rb').read(); assert b[:8] == bytes([137, 80, 78, 71, 13, 10, 26, 10]); w, h = struct.unpack('>II', b[16:24]); assert (w, h) == (6 * 64 + 5 * 4, 64), (w, h); print('PASS')\"")
    set_tests_properties("bmpc-eval: a video and a filmstrip of an episode, headless" PROPERTIES FIXTURES_REQUIRED dmc_run
      PASS_REGULAR_EXPRESSION "network-episode0.mp4.*strip.png.*PASS")
    add_test(NAME "bmpc-train: --video-every records evaluation episodes" COMMAND bash -c
      "rm -rf ${run_dir}_video_train && $<TARGET_FILE:bmpc-train> --task pendulum-swingup --preset cpu --threads 1 ${light_text} --steps 1000 --seed-steps 500 --eval-every 500 --eval-episodes 1 --video-every 1000 --width 64 --height 64 --out ${run_dir}_video_train && ls ${run_dir}_video_train/videos && test \"$(${count_frames_text} ${run_dir}_video_train/videos/step-000001000-network.mp4)\" = 64,64,501 && test ! -e ${run_dir}_video_train/videos/step-000000500-network.mp4 && echo PASS")
    set_tests_properties("bmpc-train: --video-every records evaluation episodes" PROPERTIES
      PASS_REGULAR_EXPRESSION "step-000000000-network.mp4.*step-000001000-network.mp4.*PASS")
  endif()
  if(SYSTEM_PYTHON3)
    # docs/results.md's returns table against the committed metrics CSVs, and a copy of it
    # with one number changed, which must be found.
    set(results_docs ${PROJECT_SOURCE_DIR}/docs)
    add_test(NAME "check_results: the results table agrees with its CSVs" COMMAND ${SYSTEM_PYTHON3}
      ${CMAKE_CURRENT_SOURCE_DIR}/check_results.py ${results_docs}/results.md ${results_docs}/results)
    set_tests_properties("check_results: the results table agrees with its CSVs" PROPERTIES
      PASS_REGULAR_EXPRESSION "all [0-9]+ rows agree with their CSVs")
    add_test(NAME "check_results: a changed number is found" COMMAND bash -c
      "sed 's/980.9\\*\\* ± 12.8/980.8** ± 12.8/' ${results_docs}/results.md > ${run_dir}_results.md && ! ${SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_results.py ${run_dir}_results.md ${results_docs}/results")
    set_tests_properties("check_results: a changed number is found" PROPERTIES
      PASS_REGULAR_EXPRESSION "'MPC, last' reads '980.8 ± 12.8', the CSVs give '980.9 ± 12.8'")
    add_test(NAME "check_results: a changed wall time is found" COMMAND bash -c
      "sed 's/| 2.3 h | 12.2 |/| 2.4 h | 12.2 |/' ${results_docs}/results.md > ${run_dir}_results_time.md && ! ${SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_results.py ${run_dir}_results_time.md ${results_docs}/results")
    set_tests_properties("check_results: a changed wall time is found" PROPERTIES
      PASS_REGULAR_EXPRESSION "time, cartpole-swingup-bmpc-cpu-s1, .*'wall time' reads '2.4 h', the CSVs give '2.3 h'")
    add_test(NAME "check_results: a changed number of the bf16 table is found" COMMAND bash -c
      "sed 's/| bf16 | 100,000 | 872.4 ± 1.1 |/| bf16 | 100,000 | 872.5 ± 1.1 |/' ${results_docs}/results.md > ${run_dir}_results_bf16.md && ! ${SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_results.py ${run_dir}_results_bf16.md ${results_docs}/results")
    set_tests_properties("check_results: a changed number of the bf16 table is found" PROPERTIES
      PASS_REGULAR_EXPRESSION "bf16, cartpole-swingup-bmpc-cpu-s1-bf16, .*'MPC, last' reads '872.5 ± 1.1', the CSVs give '872.4 ± 1.1'")
    add_test(NAME "check_results: a changed number along the curves is found" COMMAND bash -c
      "sed 's/| 510.6 | 108.3 | -402.3 |/| 510.6 | 108.3 | -402.4 |/' ${results_docs}/results.md > ${run_dir}_results_along.md && ! ${SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_results.py ${run_dir}_results_along.md ${results_docs}/results")
    set_tests_properties("check_results: a changed number along the curves is found" PROPERTIES
      PASS_REGULAR_EXPRESSION "curves, cheetah-run, tdmpc2, cpu, 1: 'network − MPC' reads '-402.4', the CSVs give '-402.3'")
    add_test(NAME "plot_curves: learning curve PNG" COMMAND ${SYSTEM_PYTHON3}
      ${CMAKE_CURRENT_SOURCE_DIR}/plot_curves.py ${run_dir} ${run_dir}_resumed --out ${run_dir}/curves.png)
    set_tests_properties("plot_curves: learning curve PNG" PROPERTIES FIXTURES_REQUIRED "dmc_run;dmc_resumed"
      PASS_REGULAR_EXPRESSION "pendulum-swingup +bmpc +MPC +1 +0 .*wrote .*curves.png")
    add_test(NAME "plot_curves: seeds aggregated with a 95% band" COMMAND ${SYSTEM_PYTHON3}
      ${CMAKE_CURRENT_SOURCE_DIR}/plot_curves.py ${run_dir}_sweep/pendulum-swingup-bmpc-cpu-s1
      ${run_dir}_sweep/pendulum-swingup-bmpc-cpu-s2 --out ${run_dir}_sweep/curves.png)
    set_tests_properties("plot_curves: seeds aggregated with a 95% band" PROPERTIES FIXTURES_REQUIRED dmc_sweep
      PASS_REGULAR_EXPRESSION "pendulum-swingup +bmpc +MPC +2 +500 +[0-9.]+  \\[[0-9.-]+, [0-9.-]+\\].*wrote .*curves.png")
    if("tdmpc2" IN_LIST BMPC_DMC_RECIPES)
      # The report of issue-style results: BMPC's two seeds and a TD-MPC2 run in one
      # table (seeds with an interval, one run with the evaluation std) and one gap figure.
      add_test(NAME "plot_curves: results table and the network-planner gap figure" COMMAND bash -c
        "${SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/plot_curves.py ${run_dir}_sweep/pendulum-swingup-bmpc-cpu-s1 ${run_dir}_sweep/pendulum-swingup-bmpc-cpu-s2 ${tdmpc2_run} --out ${run_dir}_sweep/all.png --gap ${run_dir}_sweep/gap.png --markdown ${run_dir}_sweep/table.md && test -s ${run_dir}_sweep/gap.png && cat ${run_dir}_sweep/table.md")
      set_tests_properties("plot_curves: results table and the network-planner gap figure" PROPERTIES
        FIXTURES_REQUIRED "dmc_sweep;dmc_tdmpc2" PASS_REGULAR_EXPRESSION
        "wrote .*gap.png.*\\| pendulum-swingup \\| bmpc \\| cpu \\| 1, 2 \\| 500 \\| [0-9.]+ \\[[0-9.-]+, [0-9.-]+\\] \\|.*\\| 794.7 \\| 611.6 \\|.*\\| pendulum-swingup \\| tdmpc2 \\| cpu \\| 1 \\| 1,000 \\| [0-9.]+ ± [0-9.]+ \\|")
    endif()
    # The tables plot_curves.py writes are the ones check_results.py reads: two seeds' row,
    # their times and their row along the curves recomputed from their run folders (each
    # table under its heading), the row found wrong once its interval is changed.
    add_test(NAME "check_results: a two-seed row from plot_curves.py agrees with its runs" COMMAND bash -c
      "${SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/plot_curves.py ${run_dir}_sweep/pendulum-swingup-bmpc-cpu-s1 ${run_dir}_sweep/pendulum-swingup-bmpc-cpu-s2 --out ${run_dir}_sweep/two.png --markdown ${run_dir}_sweep/two.md --along 500 && awk 'BEGIN { split(\"## Returns at 100k steps|## Time|## Along the curves\", heading, \"|\") } NR == 1 || previous == \"\" { print heading[++i] } { print; previous = $0 }' ${run_dir}_sweep/two.md > ${run_dir}_sweep/two_results.md && ${SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_results.py ${run_dir}_sweep/two_results.md ${run_dir}_sweep && sed -i 's/ \\[/ [1/' ${run_dir}_sweep/two_results.md && ! ${SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_results.py ${run_dir}_sweep/two_results.md ${run_dir}_sweep")
    set_tests_properties("check_results: a two-seed row from plot_curves.py agrees with its runs" PROPERTIES
      FIXTURES_REQUIRED dmc_sweep PASS_REGULAR_EXPRESSION
      "all 1 rows agree with their CSVs, and all 2 rows of the time table, and all 1 along the curves.*'MPC, last' reads '[0-9.]+ \\[1[0-9.-]+, [0-9.-]+\\]', the CSVs give")
  endif()
endif()
bmpc_label_folder_tests(mujoco)
