# Install rules for deployment under systemd (docs/deployment.md): service units, systemd-networkd
# files for CAN and vcan, sysusers.d/tmpfiles.d entries and the configuration in <sysconfdir>/comand.
# The programs themselves are installed by comand_add_tools (cmake/ComandTargets.cmake).
#
# Paths follow the install prefix: systemd searches /usr/local/lib/systemd/{system,network} and
# /usr/local/lib/{sysusers,tmpfiles}.d as well as /usr/lib/.... For a system install use the /usr
# prefix (configure with -DCMAKE_INSTALL_PREFIX=/usr or `cmake --install build --prefix /usr`;
# sysconfdir is then /etc; stage with DESTDIR=...). The unit files name absolute paths
# (ExecStart=, --config), generated at install time from the install prefix.

include(GNUInstallDirs)

option(COMAND_INSTALL_SYSTEMD "Install systemd units, networkd, sysusers and tmpfiles files" ON)
set(COMAND_SYSTEMD_UNIT_DIR "lib/systemd/system" CACHE STRING
    "Where service units are installed (relative to the prefix, or absolute)")
set(COMAND_SYSTEMD_NETWORK_DIR "lib/systemd/network" CACHE STRING
    "Where systemd-networkd .network/.netdev files are installed")
set(COMAND_SYSUSERS_DIR "lib/sysusers.d" CACHE STRING "Where the sysusers.d entry is installed")
set(COMAND_TMPFILES_DIR "lib/tmpfiles.d" CACHE STRING "Where the tmpfiles.d entry is installed")
set(COMAND_DAEMON_CONFIG "" CACHE FILEPATH
    "comand configuration installed as <sysconfdir>/comand/comand.yaml (default: generated from systemd/config/comand.yaml.in, HIL)")

if(COMAND_INSTALL_SYSTEMD)
  # Configure-time copies in build/systemd/ for the configure-time prefix (the unit tests read
  # them); the installed ones are generated again at install time for the install prefix
  # (cmake/ComandInstallGenerate.cmake), into build/systemd-install/.
  set(COMAND_SYSCONF_DIR "${CMAKE_INSTALL_FULL_SYSCONFDIR}/comand")
  set(COMAND_DATA_CONFIG_DIR "${CMAKE_INSTALL_FULL_DATADIR}/comand/config")
  set(_gen ${PROJECT_BINARY_DIR}/systemd)
  foreach(_in comand.service coman-sim.service comand.tmpfiles config/coman_sim.yaml config/comand.yaml
              config/comand-robot.yaml)
    configure_file(${PROJECT_SOURCE_DIR}/systemd/${_in}.in ${_gen}/${_in} @ONLY)
  endforeach()

  set(_igen ${PROJECT_BINARY_DIR}/systemd-install)
  set(_gen_args "
    set(COMAND_GEN_SOURCE_DIR \"${PROJECT_SOURCE_DIR}\")
    set(COMAND_GEN_OUT \"${_igen}\")
    set(COMAND_GEN_BINDIR \"${CMAKE_INSTALL_BINDIR}\")
    set(COMAND_GEN_DATADIR \"${CMAKE_INSTALL_DATADIR}\")
    set(COMAND_GEN_SYSCONFDIR \"${CMAKE_INSTALL_SYSCONFDIR}\")
    set(COMAND_GEN_DAEMON_CONFIG \"${COMAND_DAEMON_CONFIG}\")")
  install(CODE "${_gen_args}
    set(COMAND_GEN_WHAT units)
    include(\"${PROJECT_SOURCE_DIR}/cmake/ComandInstallGenerate.cmake\")" COMPONENT systemd)
  install(FILES ${_igen}/comand.service ${_igen}/coman-sim.service
          DESTINATION ${COMAND_SYSTEMD_UNIT_DIR} COMPONENT systemd)
  file(GLOB _networkd CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/systemd/network/*.network
                                        ${PROJECT_SOURCE_DIR}/systemd/network/*.netdev)
  install(FILES ${_networkd} DESTINATION ${COMAND_SYSTEMD_NETWORK_DIR} COMPONENT systemd)
  install(FILES ${PROJECT_SOURCE_DIR}/systemd/comand.sysusers DESTINATION ${COMAND_SYSUSERS_DIR}
          RENAME comand.conf COMPONENT systemd)
  install(FILES ${_igen}/comand.tmpfiles DESTINATION ${COMAND_TMPFILES_DIR} RENAME comand.conf
          COMPONENT systemd)

  # Configuration in <sysconfdir>/comand (/etc/comand for the /usr prefix): comand.yaml (HIL against
  # coman-sim on vcan0..4), comand-robot.yaml (the real robot, needs a bus plan with the drives'
  # data), coman_sim.yaml, gains.yaml. In the .deb these are conffiles (cmake/ComandPackaging.cmake).
  install(CODE "${_gen_args}
    set(COMAND_GEN_WHAT config)
    include(\"${PROJECT_SOURCE_DIR}/cmake/ComandInstallGenerate.cmake\")" COMPONENT config)
endif()
