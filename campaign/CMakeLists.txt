# comand::campaign — simulation campaigns (docs/campaigns.md): campaign files, run expansion,
# worker pool, SQLite results; the program coman-campaign in tools/.
find_package(SQLite3 REQUIRED)  # Debian: libsqlite3-dev
comand_add_library(campaign DEPS comand::daemon comand::sim comand::control yaml-cpp nlohmann_json::nlohmann_json spdlog::spdlog
                   PRIVATE_DEPS SQLite::SQLite3)

# The commit recorded with every run: HEAD at configure time, re-read whenever HEAD moves.
set(_commit unknown)
find_package(Git QUIET)
if(GIT_FOUND)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --short=12 HEAD
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE _head
                  RESULT_VARIABLE _rc OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse --absolute-git-dir
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE _gitdir
                  RESULT_VARIABLE _rc2 OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(_rc EQUAL 0 AND _head)
    set(_commit ${_head})
  endif()
  if(_rc2 EQUAL 0 AND EXISTS ${_gitdir}/logs/HEAD)
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_gitdir}/logs/HEAD)
  endif()
endif()
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/database.cpp PROPERTIES
                            COMPILE_DEFINITIONS COMAND_GIT_COMMIT="${_commit}")
comand_add_tools(DEPS comand::campaign CLI11::CLI11 spdlog::spdlog)
