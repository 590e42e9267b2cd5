add_library(bmpc_benchmark_options INTERFACE)
target_link_libraries(bmpc_benchmark_options INTERFACE bmpc::bmpc bmpc_build_options benchmark::benchmark_main)

add_executable(bmpc_bench_mlp mlp_bench.cpp)
target_link_libraries(bmpc_bench_mlp PRIVATE bmpc_benchmark_options)

add_executable(bmpc_bench_agent agent_bench.cpp)
target_link_libraries(bmpc_bench_agent PRIVATE bmpc_benchmark_options)
find_package(Threads REQUIRED)
target_link_libraries(bmpc_bench_agent PRIVATE Threads::Threads)

add_executable(bmpc_bench_training_step training_step_bench.cpp)
target_link_libraries(bmpc_bench_training_step PRIVATE bmpc_benchmark_options)

add_executable(bmpc_bench_kernel kernel_bench.cpp blis_product.cpp openblas_product.cpp)
target_link_libraries(bmpc_bench_kernel PRIVATE bmpc_benchmark_options)
# Debian's OpenBLAS (libopenblas-dev) and BLIS (libblis-serial-dev), where installed: the kernel
# benchmark measures their GEMM beside nn::Gemm's. Both export the BLAS and CBLAS names,
# so each is compiled in its own file, OpenBLAS is linked first, and BLIS is called by its
# own bli_ names only. The serial BLIS is preferred: the benchmark measures one thread.
function(bmpc_bench_blas name library header source define)
  string(TOUPPER "${name}" upper)
  find_path(BMPC_${upper}_INCLUDE_DIR ${header} PATH_SUFFIXES ${ARGN})
  find_library(BMPC_${upper}_LIBRARY ${library} PATH_SUFFIXES ${ARGN})
  if(BMPC_${upper}_INCLUDE_DIR AND BMPC_${upper}_LIBRARY)
    set_source_files_properties(${source} PROPERTIES COMPILE_DEFINITIONS ${define}
                                INCLUDE_DIRECTORIES "${BMPC_${upper}_INCLUDE_DIR}")
    target_link_libraries(bmpc_bench_kernel PRIVATE "${BMPC_${upper}_LIBRARY}")
    message(STATUS "bmpc: the kernel benchmark compares ${name}: ${BMPC_${upper}_LIBRARY}")
  endif()
endfunction()
bmpc_bench_blas(OpenBLAS openblas openblas_config.h openblas_product.cpp BMPC_BENCH_OPENBLAS
                openblas-pthread openblas-openmp openblas-serial openblas)
bmpc_bench_blas(BLIS blis blis.h blis_product.cpp BMPC_BENCH_BLIS blis-serial blis-pthread blis-openmp blis)

# The comparison rows run, and each library's product agrees with Eigen's (the benchmark
# checks it before timing).
if(BMPC_BUILD_TESTS)
  add_test(NAME "benchmarks: the kernel comparison runs and its products agree"
           COMMAND bmpc_bench_kernel --benchmark_filter=/64/37/256 --benchmark_min_time=0.01)
  set_tests_properties("benchmarks: the kernel comparison runs and its products agree" PROPERTIES
                       LABELS tooling FAIL_REGULAR_EXPRESSION "disagrees")
endif()
