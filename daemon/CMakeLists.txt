# comand::daemon — RT loop, supervisor, control socket, telemetry; and the programs in tools/.
file(GLOB _daemon_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
set(_tool_deps comand::control comand::hal comand::sim spdlog::spdlog yaml-cpp nlohmann_json::nlohmann_json CLI11::CLI11)
# The live view's HTTP/WebSocket server (daemon/web/) uses Boost.Beast (header-only, libboost-dev).
find_package(Boost 1.74 REQUIRED)
find_package(Threads REQUIRED)
if(_daemon_srcs)
  comand_add_library(daemon DEPS ${_tool_deps} PRIVATE_DEPS Boost::headers Threads::Threads)
  if(TARGET PkgConfig::SYSTEMD)
    target_link_libraries(comand_daemon PRIVATE PkgConfig::SYSTEMD)
    target_compile_definitions(comand_daemon PRIVATE COMAND_HAVE_SYSTEMD=1)
  endif()
  list(APPEND _tool_deps comand::daemon)
endif()
comand_add_tools(DEPS ${_tool_deps})

# The live view's page (web/) with the npm packages it imports (web/node_modules from
# scripts/install-deps.sh, `npm ci`); installed beside the configuration, served by comand
# (viewer.web_root: share/comand/web).
install(FILES ${PROJECT_SOURCE_DIR}/web/index.html ${PROJECT_SOURCE_DIR}/web/app.js
              ${PROJECT_SOURCE_DIR}/web/foxglove.js ${PROJECT_SOURCE_DIR}/web/style.css
        DESTINATION ${CMAKE_INSTALL_DATADIR}/comand/web)
foreach(_dir three/build three/examples/jsm urdf-loader/src uplot/dist)
  if(EXISTS ${PROJECT_SOURCE_DIR}/web/node_modules/${_dir})
    install(DIRECTORY ${PROJECT_SOURCE_DIR}/web/node_modules/${_dir}/
            DESTINATION ${CMAKE_INSTALL_DATADIR}/comand/web/node_modules/${_dir})
  endif()
endforeach()
