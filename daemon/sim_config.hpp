#pragma once
// coman-sim's configuration (config/sim/*.yaml): the loader the coman-sim program uses, here so
// tests can load the same file and build the same emulated machine on in-process buses.
// Strict: unknown keys, wrong types and out-of-range values are errors naming file, key and value.
#include <filesystem>
#include <map>
#include <string>

#include "hal/bus_plan.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/emulated_node.hpp"

namespace comand::daemon {

struct SimConfig {
  std::filesystem::path source;
  std::filesystem::path scenario;
  std::filesystem::path bus_plan;
  std::map<std::string, std::string> interfaces;  // bus name -> SocketCAN interface override
  std::string log_level = "info";
  double status_period_s = 10.0;      // periodic status line; 0 = none
  bool hold_until_enabled = false;    // physics frozen until the master has armed (HoldPort)
  double hold_release_delay_s = 0.0;  // SYNC time between the first torque and the release
  double free_run_after_s = 0.0;      // no SYNC this long: physics keeps real time; 0 = off
  // homing_fixtures: joint name -> the machine its drive's homing (mode 6) finds (limit switches,
  // home switch, index pulse; sim::HomingFixture). Joints not named: nothing fitted but the index.
  std::map<std::string, sim::HomingFixture> homing_fixtures;
};

// The log levels coman-sim accepts ("trace, debug, ..."), and whether `s` is one.
[[nodiscard]] bool valid_sim_log_level(const std::string& s);
[[nodiscard]] std::string sim_log_level_list();

// Reads and checks `file` (paths resolved against its directory). Throws std::runtime_error
// "FILE: key 'K': ..." naming the value seen.
[[nodiscard]] SimConfig load_sim_config(const std::filesystem::path& file);

// Checks the fixtures against the bus plan the drives are built from: every joint named must be a
// joint of `plan`, index_phase_counts below the joint's counts per motor revolution. Throws naming
// the config file, the key and the value. Call before opening any bus.
void check_homing_fixtures(const SimConfig& cfg, const hal::BusPlan& plan);

// Fits the fixtures on the drives of `net` (built from `plan`); checks them first.
void apply_homing_fixtures(const SimConfig& cfg, const hal::BusPlan& plan, sim::DriveNetwork& net);

}  // namespace comand::daemon
