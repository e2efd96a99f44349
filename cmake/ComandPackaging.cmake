# Installing comand like Debian software (docs/deployment.md): the CMake package (comandConfig.cmake
# for find_package(comand CONFIG)), man pages generated from each program's --help (help2man),
# bash completion, README and docs, and the .deb (CPack):
#
#   cmake --build build && cd build && cpack -G DEB     ->  build/comand_<version>_<arch>.deb
#   scripts/build-deb.sh [BUILD_DIR]                    (the same, from a fresh checkout)
#
# The package installs under /usr and /etc whatever prefix the build tree was configured with
# (CPACK_SET_DESTDIR: install prefix /usr at packaging time; the units and configuration are
# generated for it by cmake/ComandInstallGenerate.cmake).

include(CMakePackageConfigHelpers)

# ---- CMake package ---------------------------------------------------------------------------
if(TARGET PkgConfig::SYSTEMD)
  set(COMAND_CONFIG_NEEDS_SYSTEMD 1)
else()
  set(COMAND_CONFIG_NEEDS_SYSTEMD 0)
endif()
set(_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/comand)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/comandConfig.cmake.in
                              ${PROJECT_BINARY_DIR}/comandConfig.cmake INSTALL_DESTINATION ${_cmake_dir})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/comandConfigVersion.cmake
                                 VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(EXPORT comandTargets NAMESPACE comand:: DESTINATION ${_cmake_dir})
install(FILES ${PROJECT_BINARY_DIR}/comandConfig.cmake ${PROJECT_BINARY_DIR}/comandConfigVersion.cmake
        DESTINATION ${_cmake_dir})

# ---- documentation ---------------------------------------------------------------------------
set(_docdir ${CMAKE_INSTALL_DATADIR}/doc/comand)
install(FILES ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/LICENSE ${PROJECT_SOURCE_DIR}/packaging/copyright
        DESTINATION ${_docdir})
file(GLOB _docs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/docs/*.md)
install(FILES ${_docs} DESTINATION ${_docdir}/docs)
if(EXISTS ${PROJECT_SOURCE_DIR}/docs/img)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/img DESTINATION ${_docdir}/docs)
endif()

# ---- man pages and bash completion for every program -----------------------------------------
get_property(COMAND_TOOL_TARGETS GLOBAL PROPERTY COMAND_TOOLS)
find_program(COMAND_HELP2MAN help2man)
find_program(COMAND_GZIP gzip)
set(_man_dir ${PROJECT_BINARY_DIR}/man)
set(_man_pages "")
# The NAME line of each page (whatis); the rest comes from the program's --help and --version.
set(_whatis_comand "COMAN walking controller daemon")
set(_whatis_comanctl "command and tune a running comand daemon over its control socket")
set(_whatis_coman-sim "COMAN simulator emulating the CiA 402 drives and the IMU on SocketCAN")
set(_whatis_coman-scenario "run a comand scenario headless through the daemon runtime, report as JSON")
set(_whatis_coman-model "inspect a robot model and evaluate its rigid-body dynamics")
set(_whatis_coman-qp "solve a QPS quadratic program with comand's QP solver")
set(_whatis_coman-campaign "run, store and summarise simulation campaigns of comand scenarios")
set(_whatis_rt-jitter "measure the wake-up latency and cycle time of comand's real-time loop")
set(_whatis_coman-can "inspect EDS/DCF files and talk CANopen to drives on a SocketCAN bus")
set(_whatis_coman-view "replay a recorded comand telemetry log in the live view's web page")
if(COMAND_HELP2MAN AND COMAND_GZIP)
  foreach(_tool ${COMAND_TOOL_TARGETS})
    set(_page ${_man_dir}/${_tool}.1)
    if(NOT DEFINED _whatis_${_tool})
      message(FATAL_ERROR "cmake/ComandPackaging.cmake: no man page NAME line (_whatis_${_tool}) for the program ${_tool}")
    endif()
    add_custom_command(OUTPUT ${_page}.gz
        COMMAND ${CMAKE_COMMAND} -E make_directory ${_man_dir}
        COMMAND ${PROJECT_SOURCE_DIR}/scripts/man-include.sh $<TARGET_FILE:${_tool}> ${_page}.include
        COMMAND ${COMAND_HELP2MAN} --no-info --no-discard-stderr --section=1
                --source=comand --manual=comand "--name=${_whatis_${_tool}}"
                --include=${_page}.include --output=${_page} $<TARGET_FILE:${_tool}>
        COMMAND ${COMAND_GZIP} -9nf ${_page}
        DEPENDS ${_tool} ${PROJECT_SOURCE_DIR}/scripts/man-include.sh
        COMMENT "man page ${_tool}.1 (help2man)" VERBATIM)
    list(APPEND _man_pages ${_page}.gz)
  endforeach()
  add_custom_target(comand_man ALL DEPENDS ${_man_pages})
  install(FILES ${_man_pages} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
else()
  message(WARNING "help2man or gzip not found (scripts/install-deps.sh installs help2man): no man pages")
endif()
foreach(_tool ${COMAND_TOOL_TARGETS})
  install(FILES ${PROJECT_SOURCE_DIR}/packaging/bash-completion/comand-tools.bash
          DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions RENAME ${_tool})
endforeach()

# ---- .deb ------------------------------------------------------------------------------------
# conffiles: the configuration in /etc/comand (kept on remove, asked about on upgrade when edited).
set(_deb_gen ${PROJECT_BINARY_DIR}/deb)
set(_conffiles "")
foreach(_f comand.yaml comand-robot.yaml coman_sim.yaml gains.yaml)
  string(APPEND _conffiles "/etc/comand/${_f}\n")
endforeach()
file(WRITE ${_deb_gen}/conffiles "${_conffiles}")
foreach(_s postinst prerm postrm)
  configure_file(${PROJECT_SOURCE_DIR}/packaging/deb/${_s} ${_deb_gen}/${_s} COPYONLY
                 FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE
                                  WORLD_READ WORLD_EXECUTE)
endforeach()

set(COMAND_PACKAGE_MAINTAINER "comand developers <comand@localhost>" CACHE STRING
    "Maintainer field of the .deb")
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME comand)
set(CPACK_PACKAGE_VENDOR comand)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "real-time walking controller daemon for the COMAN humanoid")
set(CPACK_PACKAGE_DESCRIPTION
    "comand runs a three-layer walking controller (whole-body QP, gait generator, footstep MPC) on a SCHED_FIFO thread against CANopen drives over SocketCAN, or against the Bullet simulator coman-sim over virtual CAN; comanctl commands and tunes it. Also: headers, static libraries and the CMake package (find_package(comand CONFIG)).")
set(CPACK_PACKAGE_CONTACT "${COMAND_PACKAGE_MAINTAINER}")
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "${COMAND_PACKAGE_MAINTAINER}")
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# systemd-sysusers/systemd-tmpfiles (postinst), deb-systemd-helper (init-system-helpers).
set(CPACK_DEBIAN_PACKAGE_DEPENDS "systemd, init-system-helpers")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${_deb_gen}/conffiles ${_deb_gen}/postinst ${_deb_gen}/prerm ${_deb_gen}/postrm)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION TRUE)
set(CPACK_SET_DESTDIR ON)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
include(CPack)
