# Packaging tests (included from tests/CMakeLists.txt; docs/deployment.md "Packages"). They install
# the built tree, so they run after the whole build, one at a time (both regenerate
# build/systemd-install at install time).
#   packaging_install: cmake --install into a staging prefix + a find_package(comand) consumer
#   packaging_deb:     cpack -G DEB, dpkg-deb inspection, dpkg --root install/remove/purge
#   packaging_completion: the bash completion against the built programs' --help
add_test(NAME packaging_install
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/packaging/install_test.sh ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
add_test(NAME packaging_deb COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/packaging/deb_test.sh ${CMAKE_BINARY_DIR})
add_test(NAME packaging_completion
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/packaging/completion_test.sh ${CMAKE_BINARY_DIR}/bin
                 ${PROJECT_SOURCE_DIR}/packaging/bash-completion/comand-tools.bash)
set_tests_properties(packaging_install packaging_deb PROPERTIES
                     LABELS packaging RESOURCE_LOCK comand_install TIMEOUT 600 SKIP_RETURN_CODE 77)
set_tests_properties(packaging_completion PROPERTIES LABELS packaging TIMEOUT 60)

# python/comand_client (standard library only): against a fake daemon, and against comand on the
# in-process simulator (COMAND_BIN).
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME python_comand_client
           COMMAND ${Python3_EXECUTABLE} -m unittest discover -s ${PROJECT_SOURCE_DIR}/python/tests -v)
  set_tests_properties(python_comand_client PROPERTIES LABELS "python;daemon" TIMEOUT 300
                       ENVIRONMENT "COMAND_BIN=${CMAKE_BINARY_DIR}/bin")
endif()

# The docs test: every shell command shown in README.md and docs/*.md runs as shown or is listed
# with a reason (tests/docs/commands.txt); the comanctl examples against a comand on the simulator.
if(TARGET comand AND TARGET comanctl AND TARGET coman-scenario AND TARGET coman-view AND TARGET coman-qp)
  add_test(NAME docs_commands
           COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/docs/docs_commands.py ${PROJECT_SOURCE_DIR}
                   ${CMAKE_BINARY_DIR} ${CMAKE_BINARY_DIR}/docs-test)
  set_tests_properties(docs_commands PROPERTIES LABELS docs TIMEOUT 300 RESOURCE_LOCK comand_live)
endif()
