# comand::sim — Bullet (double precision) world, terrain, sensors, disturbances, drive emulation.
# Never includes control/. May use the hal/ CAN codec. assimp reads collision meshes (sim/mesh.*).
pkg_check_modules(ASSIMP REQUIRED IMPORTED_TARGET assimp)
comand_add_library(sim DEPS PkgConfig::BULLET64 comand::hal PRIVATE_DEPS urdfdom::urdfdom_model yaml-cpp PkgConfig::ASSIMP)
