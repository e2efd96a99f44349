# Helpers shared by every folder's CMakeLists.txt.

# Warnings (and -Werror under CI), sanitizers, Eigen no-malloc mode for one target.
function(comand_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                                           -Wold-style-cast -Wcast-align)
  if(COMAND_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(COMAND_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
  if(COMAND_EIGEN_NO_MALLOC)
    target_compile_definitions(${target} PRIVATE EIGEN_RUNTIME_NO_MALLOC)
  endif()
endfunction()

# One library per folder, sources found by glob (new files need only a re-configure).
# comand_add_library(<name> DEPS <public link deps...>)
function(comand_add_library name)
  cmake_parse_arguments(ARG "" "" "DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB_RECURSE _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  list(FILTER _srcs EXCLUDE REGEX "/tools/")
  if(NOT _srcs)
    message(STATUS "comand::${name}: no sources yet, target not created")
    return()
  endif()
  add_library(comand_${name} ${_srcs})
  add_library(comand::${name} ALIAS comand_${name})
  set_target_properties(comand_${name} PROPERTIES EXPORT_NAME ${name} POSITION_INDEPENDENT_CODE ON)
  target_include_directories(comand_${name} PUBLIC
      $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/comand>)
  target_link_libraries(comand_${name} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  comand_target_defaults(comand_${name})
  install(TARGETS comand_${name} EXPORT comandTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/comand/${name}
          FILES_MATCHING PATTERN "*.hpp" PATTERN "tools" EXCLUDE)
endfunction()

# comand_version: comand::tools::version() (daemon/tools/tool_cli.hpp), "<project version> (git
# <git describe>)", regenerated at every build so --version names the commit that was built.
function(comand_add_version_library)
  if(TARGET comand_version)
    return()
  endif()
  find_package(Git QUIET)
  set(_out ${PROJECT_BINARY_DIR}/generated/comand_version.cpp)
  add_custom_target(comand_version_file
      COMMAND ${CMAKE_COMMAND} -DOUT=${_out} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
              -DPROJECT_VERSION=${PROJECT_VERSION} -DGIT_EXECUTABLE=${GIT_EXECUTABLE}
              -P ${PROJECT_SOURCE_DIR}/cmake/ComandVersionFile.cmake
      BYPRODUCTS ${_out}
      COMMENT "comand version (git describe)" VERBATIM)
  add_library(comand_version STATIC ${_out})
  add_dependencies(comand_version comand_version_file)
  comand_target_defaults(comand_version)
endfunction()

# Every tools/<name>.cpp becomes the program <name> with '_' replaced by '-'. The programs share
# daemon/tools/tool_cli.hpp (exit codes, error messages, --version, log format).
function(comand_add_tools)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  comand_add_version_library()
  file(GLOB _tools CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/*.cpp)
  foreach(_src ${_tools})
    get_filename_component(_stem ${_src} NAME_WE)
    string(REPLACE "_" "-" _exe ${_stem})
    add_executable(${_exe} ${_src})
    target_link_libraries(${_exe} PRIVATE ${ARG_DEPS} comand_version CLI11::CLI11 spdlog::spdlog)
    target_include_directories(${_exe} PRIVATE ${PROJECT_SOURCE_DIR})
    comand_target_defaults(${_exe})
    set_property(GLOBAL APPEND PROPERTY COMAND_TOOLS ${_exe})
    install(TARGETS ${_exe} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endforeach()
endfunction()
