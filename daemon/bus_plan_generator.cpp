#include "daemon/bus_plan_generator.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace comand::daemon {

std::string generated_bus_plan_yaml(const control::Robot& robot, double cycle_rate_hz) {
  const control::Model& m = robot.model;
  const std::string where = robot.description.source.string();
  struct Bus {
    std::string name;
    std::vector<int> joints;
    int divider = 1;
  };
  std::vector<Bus> buses;
  const char* side[2] = {"left_leg", "right_leg"};
  // Mimic joints have no actuator of their own (their leader's drives them through the mechanism:
  // a split knee's linkage, a gripper's gear), in the legs as in the upper body.
  for (std::size_t s = 0; s < 2; ++s) {
    std::vector<int> leg;
    for (const int j : robot.indices.leg_joints[s])
      if (!robot.model.joint(j).is_mimic()) leg.push_back(j);
    const std::size_t n_bus = (leg.size() + kLegJointsPerBus - 1) / kLegJointsPerBus;
    for (std::size_t b = 0; b < n_bus; ++b) {
      // (std::string appends, not "literal" + string: GCC 12 reports a false -Wrestrict there.)
      std::string name(side[s]);
      if (n_bus > 1) {
        name.push_back('_');
        name.push_back(static_cast<char>('a' + b));
      }
      Bus bus{name, {}, 1};
      for (std::size_t k = b * kLegJointsPerBus; k < std::min(leg.size(), (b + 1) * kLegJointsPerBus); ++k)
        bus.joints.push_back(leg[k]);
      buses.push_back(bus);
    }
  }
  std::vector<int> upper;
  for (const int j : robot.indices.upper_body_joints)
    if (!robot.model.joint(j).is_mimic()) upper.push_back(j);
  const std::size_t first_upper = buses.size();
  for (std::size_t k = 0; k < upper.size(); k += kUpperJointsPerBus) {
    std::string name("upper");
    if (upper.size() > kUpperJointsPerBus) name.append("_").append(std::to_string(k / kUpperJointsPerBus));
    Bus bus{name, {}, kUpperRateDivider};
    for (std::size_t i = k; i < std::min(upper.size(), k + kUpperJointsPerBus); ++i) bus.joints.push_back(upper[i]);
    buses.push_back(bus);
  }
  if (upper.empty()) buses.push_back(Bus{"imu", {}, 1});

  std::ostringstream y;
  y.precision(10);
  y << "# bus plan generated from " << where << " (daemon/bus_plan_generator.hpp)\n"
    << "cycle_rate_hz: " << cycle_rate_hz << "\n"
    << "heartbeat_producer_ms: 100\nheartbeat_timeout_ms: 250\nrpdo_timeout_ms: 20\n"
    << "master_heartbeat_ms: 10\nmaster_heartbeat_timeout_ms: 50\ntpdo_miss_limit: 5\nsdo_timeout_ms: 50\n"
    << "boot_timeout_ms: 2000\nbuses:\n";
  for (std::size_t b = 0; b < buses.size(); ++b)
    y << "  - {name: " << buses[b].name << ", interface: vcan" << b << ", bitrate: 1000000, data_bitrate: 5000000}\n";
  y << "joints:\n";
  int node = 1;
  for (const Bus& bus : buses) {
    for (int j : bus.joints) {
      const control::JointInfo& info = m.joint(j);
      if (!(info.effort_limit > 0.0) || !std::isfinite(info.effort_limit)) {
        throw std::runtime_error(where + ": joint '" + info.name +
                                 "' has no effort limit in the URDF (<limit effort>): it is the drive's torque limit of the "
                                 "generated bus plan; give one, or name a bus plan in the daemon configuration");
      }
      y << "  - {name: " << info.name << ", bus: " << bus.name << ", node: " << node++
        << ", gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: "
        << info.effort_limit * 2.0 / 3.0 << ", max_torque_nm: " << info.effort_limit << ", rate_divider: " << bus.divider
        << "}\n";
    }
  }
  if (node > 126) throw std::runtime_error(where + ": too many joints for generated CANopen node ids (at most 125)");
  const std::string imu_bus = upper.empty() ? std::string("imu") : buses[first_upper].name;
  y << "imu: {name: imu, bus: " << imu_bus << ", node: " << node << ", rate_divider: 1}\n";
  return y.str();
}

hal::BusPlan generate_bus_plan(const control::Robot& robot, double cycle_rate_hz) {
  const std::string source = "bus plan generated from " + robot.description.source.string();
  hal::BusPlan plan = hal::parse_bus_plan(generated_bus_plan_yaml(robot, cycle_rate_hz), source);
  plan.source = source;
  (void)hal::check_bus_loads(hal::compute_bus_loads(plan), plan);  // throws above 100 %
  return plan;
}

}  // namespace comand::daemon
