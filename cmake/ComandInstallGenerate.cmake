# Included at install time (install(CODE) in cmake/ComandInstallSystemd.cmake): generates the unit,
# tmpfiles and configuration files from systemd/*.in for the prefix being installed to, and
# installs the configuration into <sysconfdir>/comand. So `cmake --install build --prefix /usr`
# and `cpack -G DEB` (prefix /usr) give /usr/bin and /etc/comand paths whatever prefix the build
# was configured with. Inputs (set by the caller): COMAND_GEN_SOURCE_DIR, COMAND_GEN_OUT,
# COMAND_GEN_BINDIR, COMAND_GEN_DATADIR, COMAND_GEN_SYSCONFDIR (the CMAKE_INSTALL_* values, relative
# or absolute), COMAND_GEN_DAEMON_CONFIG (a user file for comand.yaml, or empty), COMAND_GEN_WHAT
# (units: the unit and tmpfiles files; config: install the configuration too).

set(_prefix "${CMAKE_INSTALL_PREFIX}")
string(REGEX REPLACE "/+$" "" _prefix "${_prefix}")
macro(_comand_full var rel)
  if(IS_ABSOLUTE "${rel}")
    set(${var} "${rel}")
  else()
    set(${var} "${_prefix}/${rel}")
  endif()
endmacro()
_comand_full(CMAKE_INSTALL_FULL_BINDIR "${COMAND_GEN_BINDIR}")
_comand_full(_datadir "${COMAND_GEN_DATADIR}")
# sysconfdir as GNUInstallDirs maps it: /etc for the /usr (and /) prefix, /etc/opt/... for /opt/...
if(IS_ABSOLUTE "${COMAND_GEN_SYSCONFDIR}")
  set(_sysconf "${COMAND_GEN_SYSCONFDIR}")
elseif(COMAND_GEN_SYSCONFDIR STREQUAL "etc" AND (_prefix STREQUAL "/usr" OR _prefix STREQUAL ""))
  set(_sysconf "/etc")
elseif(COMAND_GEN_SYSCONFDIR STREQUAL "etc" AND _prefix MATCHES "^/opt/")
  set(_sysconf "/etc${_prefix}")
else()
  set(_sysconf "${_prefix}/${COMAND_GEN_SYSCONFDIR}")
endif()
set(COMAND_SYSCONF_DIR "${_sysconf}/comand")
set(COMAND_DATA_CONFIG_DIR "${_datadir}/comand/config")

foreach(_in comand.service coman-sim.service comand.tmpfiles config/coman_sim.yaml config/comand.yaml
            config/comand-robot.yaml)
  configure_file("${COMAND_GEN_SOURCE_DIR}/systemd/${_in}.in" "${COMAND_GEN_OUT}/${_in}" @ONLY)
endforeach()

if(COMAND_GEN_WHAT STREQUAL "config")
  # file(INSTALL) puts $DESTDIR in front, as install() does.
  set(_dest "${COMAND_SYSCONF_DIR}")
  file(INSTALL DESTINATION "${_dest}" TYPE FILE FILES "${COMAND_GEN_OUT}/config/coman_sim.yaml"
       "${COMAND_GEN_OUT}/config/comand-robot.yaml")
  if(COMAND_GEN_DAEMON_CONFIG)
    file(INSTALL DESTINATION "${_dest}" TYPE FILE RENAME comand.yaml FILES "${COMAND_GEN_DAEMON_CONFIG}")
  else()
    file(INSTALL DESTINATION "${_dest}" TYPE FILE FILES "${COMAND_GEN_OUT}/config/comand.yaml")
  endif()
  file(INSTALL DESTINATION "${_dest}" TYPE FILE RENAME gains.yaml
       FILES "${COMAND_GEN_SOURCE_DIR}/config/controller/coman.yaml")
endif()
