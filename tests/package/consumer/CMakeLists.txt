cmake_minimum_required(VERSION 3.20)
project(bmpc_consumer LANGUAGES CXX)

find_package(bmpc 0.1 CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE bmpc::bmpc)
