# Tests mirror the tree: tests/<module>/test_<name>.cpp becomes the executable test_<module>_<name>,
# each gtest case registered with ctest. tests/support holds shared helpers (allocation counter,
# paths, processes; header-only: runtime_fixture.hpp, drive_rig.hpp, the master + emulated drives rig).
include(GoogleTest)

add_library(comand_test_support STATIC support/alloc_counter.cpp support/paths.cpp support/process.cpp)
target_include_directories(comand_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(comand_test_support PUBLIC GTest::gtest)
target_compile_definitions(comand_test_support PRIVATE
    COMAND_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    COMAND_REFERENCE_DIR="${PROJECT_SOURCE_DIR}/../shared/reference"
    COMAND_BINARY_DIR="${PROJECT_BINARY_DIR}")
comand_target_defaults(comand_test_support)

# comand_add_tests(<module> DEPS <libs...>)
function(comand_add_tests module)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB _tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/test_*.cpp)
  foreach(_src ${_tests})
    get_filename_component(_stem ${_src} NAME_WE)
    string(REGEX REPLACE "^test_" "" _name ${_stem})
    set(_exe test_${module}_${_name})
    add_executable(${_exe} ${_src})
    target_link_libraries(${_exe} PRIVATE comand_test_support GTest::gtest_main GTest::gmock ${ARG_DEPS})
    comand_target_defaults(${_exe})
    set_target_properties(${_exe} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
    gtest_discover_tests(${_exe} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                         PROPERTIES LABELS ${module} DISCOVERY_TIMEOUT 60)
  endforeach()
  # A module may add special tests (HIL in a VM, fuzz smoke runs) in tests/<module>/extra.cmake.
  include(${CMAKE_CURRENT_SOURCE_DIR}/${module}/extra.cmake OPTIONAL)
endfunction()

set(_control_test_deps comand::control)
if(TARGET mujoco::mujoco)
  list(APPEND _control_test_deps mujoco::mujoco)
endif()
if(TARGET comand::control)
  comand_add_tests(control DEPS ${_control_test_deps})
endif()
if(TARGET comand::hal)
  comand_add_tests(hal DEPS comand::hal)
endif()
if(TARGET comand::sim)
  # Simulator tests may compare against control/ dynamics (an independent engine check).
  set(_sim_test_deps comand::sim)
  if(TARGET comand::control)
    list(APPEND _sim_test_deps comand::control)
  endif()
  comand_add_tests(sim DEPS ${_sim_test_deps})
endif()
if(TARGET comand::daemon)
  comand_add_tests(daemon DEPS comand::daemon)
endif()
if(TARGET comand::campaign)
  comand_add_tests(campaign DEPS comand::campaign)
endif()

# Installing: staged install + find_package consumer, the .deb, bash completion (tests/packaging).
include(${CMAKE_CURRENT_SOURCE_DIR}/packaging/tests.cmake)
# The live view (node + chromium tests, coman-plot on their telemetry).
include(${CMAKE_CURRENT_SOURCE_DIR}/web/web_tests.cmake)
