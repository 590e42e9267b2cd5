find_package(benchmark REQUIRED)

add_library(bmpc_benchmark_options INTERFACE)
target_link_libraries(bmpc_benchmark_options INTERFACE bmpc::bmpc bmpc_build_options benchmark::benchmark_main)

add_executable(bmpc_bench_mlp mlp_bench.cpp)
target_link_libraries(bmpc_bench_mlp PRIVATE bmpc_benchmark_options)

add_executable(bmpc_bench_agent agent_bench.cpp)
target_link_libraries(bmpc_bench_agent PRIVATE bmpc_benchmark_options)
find_package(Threads REQUIRED)
target_link_libraries(bmpc_bench_agent PRIVATE Threads::Threads)
