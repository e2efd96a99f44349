# Install rules for deployment under systemd (docs/deployment.md): service units, systemd-networkd
# files for CAN and vcan, sysusers.d/tmpfiles.d entries and the configuration in <sysconfdir>/comand.
# The programs themselves are installed by comand_add_tools (cmake/ComandTargets.cmake).
#
# Paths follow the install prefix: systemd searches /usr/local/lib/systemd/{system,network} and
# /usr/local/lib/{sysusers,tmpfiles}.d as well as /usr/lib/.... For a system package configure with
#   -DCMAKE_INSTALL_PREFIX=/usr -DCMAKE_INSTALL_SYSCONFDIR=/etc
# The unit files name absolute paths (ExecStart=, --config), taken from the configure-time prefix.

include(GNUInstallDirs)

option(COMAND_INSTALL_SYSTEMD "Install systemd units, networkd, sysusers and tmpfiles files" ON)
set(COMAND_SYSTEMD_UNIT_DIR "lib/systemd/system" CACHE STRING
    "Where service units are installed (relative to the prefix, or absolute)")
set(COMAND_SYSTEMD_NETWORK_DIR "lib/systemd/network" CACHE STRING
    "Where systemd-networkd .network/.netdev files are installed")
set(COMAND_SYSUSERS_DIR "lib/sysusers.d" CACHE STRING "Where the sysusers.d entry is installed")
set(COMAND_TMPFILES_DIR "lib/tmpfiles.d" CACHE STRING "Where the tmpfiles.d entry is installed")
set(COMAND_DAEMON_CONFIG "" CACHE FILEPATH
    "comand configuration installed as <sysconfdir>/comand/comand.yaml (default: generated from systemd/config/comand.yaml.in)")

if(COMAND_INSTALL_SYSTEMD)
  # Absolute paths written into the generated files.
  set(COMAND_SYSCONF_DIR "${CMAKE_INSTALL_FULL_SYSCONFDIR}/comand")
  set(COMAND_DATA_CONFIG_DIR "${CMAKE_INSTALL_FULL_DATADIR}/comand/config")

  set(_gen ${PROJECT_BINARY_DIR}/systemd)
  foreach(_in comand.service coman-sim.service comand.tmpfiles config/coman_sim.yaml config/comand.yaml)
    configure_file(${PROJECT_SOURCE_DIR}/systemd/${_in}.in ${_gen}/${_in} @ONLY)
  endforeach()

  install(FILES ${_gen}/comand.service ${_gen}/coman-sim.service
          DESTINATION ${COMAND_SYSTEMD_UNIT_DIR} COMPONENT systemd)
  file(GLOB _networkd CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/systemd/network/*.network
                                        ${PROJECT_SOURCE_DIR}/systemd/network/*.netdev)
  install(FILES ${_networkd} DESTINATION ${COMAND_SYSTEMD_NETWORK_DIR} COMPONENT systemd)
  install(FILES ${PROJECT_SOURCE_DIR}/systemd/comand.sysusers DESTINATION ${COMAND_SYSUSERS_DIR}
          RENAME comand.conf COMPONENT systemd)
  install(FILES ${_gen}/comand.tmpfiles DESTINATION ${COMAND_TMPFILES_DIR} RENAME comand.conf
          COMPONENT systemd)

  # Configuration: coman-sim's with absolute paths into the installed tree; comand's as written.
  install(FILES ${_gen}/config/coman_sim.yaml
          DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/comand COMPONENT config)
  if(COMAND_DAEMON_CONFIG)
    install(FILES ${COMAND_DAEMON_CONFIG} DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/comand
            RENAME comand.yaml COMPONENT config)
  else()
    install(FILES ${_gen}/config/comand.yaml DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/comand
            COMPONENT config)
  endif()
  install(FILES ${PROJECT_SOURCE_DIR}/config/controller/coman.yaml
          DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/comand RENAME gains.yaml COMPONENT config)
endif()
