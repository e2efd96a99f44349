# comand::hal — CAN transports, CANopen/CiA 402, EDS/DCF, bus plans, RobotHardware.
comand_add_library(hal DEPS PRIVATE_DEPS spdlog::spdlog yaml-cpp)

# The generic device descriptions (config/hal/eds/*.eds) compiled into the library, so a plan
# without an 'eds' key and the emulated drives use the very same text as the shipped files.
set(_eds_dir ${PROJECT_SOURCE_DIR}/config/hal/eds)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${_eds_dir}/comand_cia402_drive.eds ${_eds_dir}/comand_imu.eds ${CMAKE_CURRENT_SOURCE_DIR}/eds_generic.cpp.in)
file(READ ${_eds_dir}/comand_cia402_drive.eds COMAND_EDS_DRIVE)
file(READ ${_eds_dir}/comand_imu.eds COMAND_EDS_IMU)
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/eds_generic.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/eds_generic.cpp @ONLY)
target_sources(comand_hal PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/eds_generic.cpp)
