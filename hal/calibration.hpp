#pragma once
// Joint offset calibration (absolute encoders, or incremental ones after homing): with the robot
// held in a known pose, the position actual value (0x6064) of every drive is read by SDO
// (RobotHardware::read_position_counts, drives not enabled) and each joint's offset_rad is the one
// that maps those counts to the pose:
//     offset_rad = q_pose - direction * counts * 2 pi / (counts_per_rev * gear_ratio)
// The offsets are stored in a YAML file ({offsets: {joint: rad}}) that a bus plan names with
// `offsets_file:`; the plan's offset_rad of the joints listed there is replaced at load time.
// Configuration time only: throws std::runtime_error naming the file, key and value.

#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "hal/bus_plan.hpp"

namespace comand::hal {

struct JointOffset {
  std::string joint;
  std::int32_t counts = 0;   // position actual value read at the pose
  double pose_rad = 0.0;     // the joint angle the pose says
  double offset_rad = 0.0;   // new offset_rad
  double previous_rad = 0.0; // the plan's offset_rad before
};

// A pose file: {joints: {name: rad, ...}} naming every joint of the plan (a calibration pose must
// be complete), or nothing for "all zero" (pose_file empty).
[[nodiscard]] std::map<std::string, double> load_pose(const std::filesystem::path& pose_file, const BusPlan& plan);

// counts in plan joint order.
[[nodiscard]] std::vector<JointOffset> compute_offsets(const BusPlan& plan, std::span<const std::int32_t> counts,
                                                       const std::map<std::string, double>& pose);

// The offsets file's text (comment header, then {offsets: {...}} with 9 significant decimals).
[[nodiscard]] std::string format_offsets(const std::vector<JointOffset>& offsets, const std::string& comment);

// Read an offsets file; every name must be a plan joint. {joint: offset_rad}.
[[nodiscard]] std::map<std::string, double> load_offsets(const std::filesystem::path& file, const BusPlan& plan);

}  // namespace comand::hal
