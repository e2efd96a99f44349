#pragma once
// A bus plan generated from the robot description when a daemon configuration names none
// (docs/new-robot.md): every movable joint gets a CiA 402 drive whose torque limit is the URDF
// effort limit, the IMU a node of its own. Simulation values for what a URDF does not say (gear
// ratio 100, 4096-count encoders, direction +1, offset 0, rated torque 2/3 of the limit,
// interfaces vcan0, vcan1, ...): write a real plan before running a robot.
// Layout: each leg on buses of at most kLegJointsPerBus drives at the full SYNC rate; the upper
// body on buses of at most kUpperJointsPerBus drives at 1/kUpperRateDivider of it, the IMU at the
// full rate on the first of them (on a bus of its own when there is no upper body). Configuration
// time only.

#include <string>

#include "control/robot_description.hpp"
#include "hal/bus_plan.hpp"

namespace comand::daemon {

inline constexpr int kLegJointsPerBus = 3;
inline constexpr int kUpperJointsPerBus = 12;
inline constexpr int kUpperRateDivider = 4;

// The plan as YAML (hal/bus_plan.hpp format). Throws std::runtime_error naming the joint when a
// movable joint has no effort limit in the URDF.
[[nodiscard]] std::string generated_bus_plan_yaml(const control::Robot& robot, double cycle_rate_hz);

// The same plan parsed and checked like a file (loads within kBusLoadLimit); its `source` reads
// "bus plan generated from <robot.yaml>".
[[nodiscard]] hal::BusPlan generate_bus_plan(const control::Robot& robot, double cycle_rate_hz);

}  // namespace comand::daemon
