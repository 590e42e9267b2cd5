# libFuzzer targets for the parsers of external input (docs/reliability.md): the
# checkpoint loader, the metrics.csv check of a resumed run, and the programs' command
# lines and configuration text. Each is a ctest test that fuzzes for BMPC_FUZZ_SECONDS from a seed
# corpus of real files (written by bmpc_fuzz_seeds, or kept in corpus/).

if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "BMPC_BUILD_FUZZERS needs clang, e.g. -DCMAKE_CXX_COMPILER=clang++-14")
endif()
find_package(Threads REQUIRED)
set(BMPC_FUZZ_SECONDS 60 CACHE STRING "Seconds each fuzzer runs as a test")

add_executable(bmpc_fuzz_seeds seeds.cpp)
target_include_directories(bmpc_fuzz_seeds PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(bmpc_fuzz_seeds PRIVATE bmpc::bmpc Threads::Threads)

set(corpus ${CMAKE_CURRENT_BINARY_DIR}/corpus)
add_test(NAME "fuzz: seed corpus" COMMAND bmpc_fuzz_seeds ${corpus}/seeds)
set_tests_properties("fuzz: seed corpus" PROPERTIES FIXTURES_SETUP fuzz_seeds)

find_package(CLI11 REQUIRED CONFIG)
file(COPY corpus/command_line DESTINATION ${corpus}/seeds)

function(bmpc_add_fuzzer name source seeds title)
  add_executable(${name} ${source})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g -O1 -UNDEBUG)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE bmpc::bmpc Threads::Threads)
  # New inputs go to corpus/<seeds>; findings to findings/ (the test then fails).
  file(MAKE_DIRECTORY ${corpus}/${seeds} ${CMAKE_CURRENT_BINARY_DIR}/findings)
  add_test(NAME "fuzz: ${title}"
    COMMAND ${name} -max_total_time=${BMPC_FUZZ_SECONDS} -timeout=10 -rss_limit_mb=4096 -print_final_stats=1
      -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/findings/${seeds}- ${corpus}/${seeds} ${corpus}/seeds/${seeds})
  set_tests_properties("fuzz: ${title}" PROPERTIES FIXTURES_REQUIRED fuzz_seeds TIMEOUT 600
    ENVIRONMENT "UBSAN_OPTIONS=print_stacktrace=1;ASAN_OPTIONS=detect_leaks=1")
endfunction()
bmpc_add_fuzzer(bmpc_fuzz_checkpoint checkpoint_fuzz.cpp checkpoint "checkpoint loader")
bmpc_add_fuzzer(bmpc_fuzz_metrics metrics_fuzz.cpp metrics "metrics.csv check on resume")
bmpc_add_fuzzer(bmpc_fuzz_command_line command_line_fuzz.cpp command_line "command lines and configuration text")
target_include_directories(bmpc_fuzz_command_line PRIVATE ${PROJECT_SOURCE_DIR}/examples/mujoco ${PROJECT_SOURCE_DIR}/examples)
target_link_libraries(bmpc_fuzz_command_line PRIVATE CLI11::CLI11)
