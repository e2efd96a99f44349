# A project outside comand that uses an installed comand through find_package (tests/packaging).
cmake_minimum_required(VERSION 3.25)
project(comand_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(comand 0.1 CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE comand::daemon comand::control)
