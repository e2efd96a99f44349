#pragma once
// `comanctl calibrate`: joint offsets from a known pose (hal/calibration.hpp, docs/hal.md
// "Offsets and calibration"). Unlike the other commands it does not talk to the daemon: run it with
// comand stopped and the robot held in the pose. It boots the plan's nodes (RobotHardware
// configure: NMT reset, identity, PDO configuration), reads every drive's position actual value
// 0x6064 by SDO with the drives disabled, computes offset_rad per joint and writes the offsets file
// atomically (temporary file, fsync, rename: the old file or the new one, never half of one).
// --emulate runs the same procedure against emulated drives (in-process buses) standing at the
// pose and mounted as the plan says: a dry run without hardware (the offsets written are the
// plan's own).

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>
#include <thread>
#include <vector>

#include "daemon/atomic_file.hpp"
#include "hal/bus_transports.hpp"
#include "hal/calibration.hpp"
#include "hal/robot_hardware.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/joint_physics_port.hpp"

namespace comand::tools {

struct CalibrateArgs {
  std::string plan;              // bus plan YAML
  std::string pose;              // pose YAML ({joints: {name: rad}}); empty = every joint at 0
  std::string out;               // offsets file; empty = the plan's offsets_file
  std::string interface_prefix;  // plan bus k on <prefix><k>
  bool emulate = false;
  bool dry_run = false;
};

// Exit code 0, or 1 with one error line on stderr.
inline int run_calibrate(const CalibrateArgs& a) {
  try {
    hal::BusPlan plan = hal::load_bus_plan(a.plan);
    if (!a.interface_prefix.empty()) {
      for (std::size_t k = 0; k < plan.buses.size(); ++k) plan.buses[k].interface = a.interface_prefix + std::to_string(k);
    }
    const std::map<std::string, double> pose = hal::load_pose(a.pose, plan);
    const std::filesystem::path out = a.out.empty() ? plan.offsets_file : std::filesystem::path(a.out);
    if (out.empty() && !a.dry_run) {
      throw std::runtime_error(plan.source + ": no --out given and the plan has no offsets_file: where should the offsets go?");
    }
    std::vector<std::int32_t> counts;
    if (a.emulate) {
      hal::InprocBuses buses = hal::open_inproc_buses(plan, 2);
      sim::IntegratorPhysics physics(plan.joints.size());
      for (std::size_t j = 0; j < plan.joints.size(); ++j) physics.positions()[j] = pose.at(plan.joints[j].name);
      const std::vector<hal::CanTransport*> sim_side = buses.side(1);
      sim::DriveNetwork net(plan, sim_side, physics);
      std::int64_t t_ns = 1'000'000'000;
      hal::RobotHardwareOptions o;
      o.clock = [&t_ns] { return t_ns; };
      o.wait_hook = [&] {
        t_ns += 1'000'000;
        (void)net.poll(t_ns);
      };
      hal::RobotHardware hw(plan, buses.side(0), o);
      net.power_on(t_ns);
      hw.configure();
      counts = hw.read_position_counts();
    } else {
      std::vector<std::unique_ptr<hal::CanTransport>> buses = hal::open_socketcan_buses(plan);
      hal::RobotHardwareOptions o;
      o.wait_hook = [] { std::this_thread::sleep_for(std::chrono::milliseconds(1)); };
      hal::RobotHardware hw(plan, hal::raw(buses), o);
      hw.configure();  // the nodes stay pre-operational, the drives disabled
      counts = hw.read_position_counts();
    }
    const std::vector<hal::JointOffset> offsets = hal::compute_offsets(plan, counts, pose);
    std::printf("%-10s %12s %12s %14s %14s %12s\n", "joint", "counts", "pose_rad", "offset_rad", "previous_rad", "change_rad");
    for (const hal::JointOffset& j : offsets) {
      std::printf("%-10s %12d %12.6f %14.9f %14.9f %12.9f\n", j.joint.c_str(), j.counts, j.pose_rad, j.offset_rad, j.previous_rad,
                  j.offset_rad - j.previous_rad);
    }
    if (a.dry_run) {
      std::printf("dry run: nothing written\n");
      return 0;
    }
    const std::string comment = "bus plan " + plan.source + ", pose " + (a.pose.empty() ? std::string("all joints at 0") : a.pose) +
                                (a.emulate ? ", emulated drives" : "");
    daemon::write_file_atomically(out, hal::format_offsets(offsets, comment));
    std::printf("wrote %s (%zu joints); a bus plan reads it with offsets_file: %s\n", out.string().c_str(), offsets.size(),
                out.filename().string().c_str());
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "comanctl: calibrate: " << e.what() << '\n';
    return 1;
  }
}

}  // namespace comand::tools
