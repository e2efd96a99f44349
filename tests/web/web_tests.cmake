# The live view's tests (docs/viewer.md), node scripts in web/tests/ against a real comand on the
# simulator: the page in headless chromium (playwright-core over the DevTools protocol) and a
# Foxglove WebSocket client (@foxglove/ws-protocol). Then coman-plot on the telemetry of that walk.
# They skip (77) without node, chromium or web/node_modules (scripts/install-deps.sh installs them).
find_program(COMAND_NODE node)
if(COMAND_NODE AND TARGET comand AND TARGET comanctl)
  set(_web ${PROJECT_SOURCE_DIR}/web)
  add_test(NAME web_browser
           COMMAND ${PROJECT_SOURCE_DIR}/tests/web/run_node_test.sh ${COMAND_NODE} ${_web}/tests/browser_test.mjs
                   ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/web-test/browser)
  set_tests_properties(web_browser PROPERTIES LABELS web SKIP_RETURN_CODE 77 TIMEOUT 420
                       FIXTURES_SETUP viewer_walk_log RESOURCE_LOCK comand_live)
  add_test(NAME web_browser_meshes
           COMMAND ${PROJECT_SOURCE_DIR}/tests/web/run_node_test.sh ${COMAND_NODE} ${_web}/tests/mesh_test.mjs
                   ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/web-test/meshes)
  set_tests_properties(web_browser_meshes PROPERTIES LABELS web SKIP_RETURN_CODE 77 TIMEOUT 180
                       RESOURCE_LOCK comand_live)
  add_test(NAME web_foxglove_client
           COMMAND ${PROJECT_SOURCE_DIR}/tests/web/run_node_test.sh ${COMAND_NODE} ${_web}/tests/foxglove_client_test.mjs
                   ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/web-test/foxglove)
  set_tests_properties(web_foxglove_client PROPERTIES LABELS web SKIP_RETURN_CODE 77 TIMEOUT 120
                       RESOURCE_LOCK comand_live)
  add_test(NAME web_mcap_export
           COMMAND ${PROJECT_SOURCE_DIR}/tests/web/run_node_test.sh ${COMAND_NODE} ${_web}/tests/mcap_test.mjs
                   ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/web-test/walk-figures/log/walk.csv
                   ${CMAKE_BINARY_DIR}/web-test/mcap)
  set_tests_properties(web_mcap_export PROPERTIES LABELS web SKIP_RETURN_CODE 77 TIMEOUT 120
                       FIXTURES_REQUIRED scenario_walk_log)
  add_test(NAME coman_plot_telemetry
           COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/web/test_coman_plot.py
                   ${PROJECT_SOURCE_DIR}/scripts/coman-plot ${CMAKE_BINARY_DIR}/web-test/browser/telemetry
                   ${CMAKE_BINARY_DIR}/web-test/plots)
  set_tests_properties(coman_plot_telemetry PROPERTIES LABELS web TIMEOUT 120 SKIP_RETURN_CODE 77
                       FIXTURES_REQUIRED viewer_walk_log)
endif()

# The server's C++ test talks WebSocket with Boost.Beast too.
if(TARGET test_daemon_viewer_server)
  find_package(Boost 1.74 REQUIRED)
  target_link_libraries(test_daemon_viewer_server PRIVATE Boost::headers)
endif()

# scripts/walk-figures.sh (docs/walking.md's figures): coman-scenario --log in comand's telemetry
# format, coman-plot on it; the log is then checked by coman-plot's data test and the MCAP export.
if(TARGET coman-scenario AND TARGET coman-view)
  add_test(NAME walk_figures
           COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/web/test_walk_figures.py ${PROJECT_SOURCE_DIR}
                   ${CMAKE_BINARY_DIR} ${CMAKE_BINARY_DIR}/web-test/walk-figures)
  set_tests_properties(walk_figures PROPERTIES LABELS web TIMEOUT 180 FIXTURES_SETUP scenario_walk_log)
  add_test(NAME coman_plot_scenario_log
           COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/web/test_coman_plot.py
                   ${PROJECT_SOURCE_DIR}/scripts/coman-plot ${CMAKE_BINARY_DIR}/web-test/walk-figures/log/walk.csv
                   ${CMAKE_BINARY_DIR}/web-test/plots-scenario)
  set_tests_properties(coman_plot_scenario_log PROPERTIES LABELS web TIMEOUT 120 SKIP_RETURN_CODE 77
                       FIXTURES_REQUIRED scenario_walk_log)
endif()

# coman-scenario --view: the view of a scenario run, and the same report as without it.
if(TARGET coman-scenario)
  add_test(NAME coman_scenario_view
           COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/web/test_scenario_view.py
                   ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR})
  set_tests_properties(coman_scenario_view PROPERTIES LABELS web TIMEOUT 120)
endif()
