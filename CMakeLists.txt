cmake_minimum_required(VERSION 3.25)
project(comand VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Real-time three-layer walking controller daemon for torque-controlled humanoids")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Binaries and libraries land in build/bin and build/lib.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

if(DEFINED ENV{CI})
  set(_comand_werror_default ON)
else()
  set(_comand_werror_default OFF)
endif()
option(COMAND_WERROR "Treat compiler warnings as errors (ON under CI)" ${_comand_werror_default})
option(COMAND_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(COMAND_EIGEN_NO_MALLOC "Compile with EIGEN_RUNTIME_NO_MALLOC so Eigen can assert on allocation" OFF)
option(COMAND_BUILD_TESTS "Build the test suite" ON)
option(COMAND_BUILD_BENCH "Build the Google Benchmark programs" ON)
# Speed options (docs/performance.md). Both off by default: -march=native binaries only run on a
# CPU with the build machine's instruction set, so they are for builds made on the robot PC itself.
option(COMAND_NATIVE "Compile everything with -march=native (binaries need the build machine's CPU)" OFF)
option(COMAND_LTO "Link-time optimisation (interprocedural optimisation) for every target" OFF)

if(COMAND_NATIVE)
  # Global, so every translation unit sees the same Eigen alignment / vector ABI.
  add_compile_options(-march=native)
endif()
if(COMAND_LTO)
  include(CheckIPOSupported)
  check_ipo_supported(RESULT _comand_ipo_ok OUTPUT _comand_ipo_msg LANGUAGES C CXX)
  if(NOT _comand_ipo_ok)
    message(FATAL_ERROR "COMAND_LTO=ON but the compiler does not support IPO: ${_comand_ipo_msg}")
  endif()
  set(CMAKE_INTERPROCEDURAL_OPTIMIZATION ON)
endif()
message(STATUS "comand: COMAND_NATIVE=${COMAND_NATIVE} COMAND_LTO=${COMAND_LTO}")

include(GNUInstallDirs)
include(cmake/ComandTargets.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(urdfdom REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(BULLET64 REQUIRED IMPORTED_TARGET bullet-float64)
pkg_check_modules(SYSTEMD IMPORTED_TARGET libsystemd)

add_subdirectory(control)
add_subdirectory(hal)
add_subdirectory(sim)
add_subdirectory(daemon)
add_subdirectory(campaign)

if(COMAND_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(mujoco QUIET)
  add_subdirectory(tests)
endif()
if(COMAND_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

install(DIRECTORY config/ DESTINATION ${CMAKE_INSTALL_DATADIR}/comand/config)
include(cmake/ComandInstallSystemd.cmake)
include(cmake/ComandPackaging.cmake)  # CMake package, man pages, completion, docs, .deb
