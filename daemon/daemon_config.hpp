#pragma once
// The daemon's configuration file (config/comand/*.yaml, docs/daemon.md): what robot, which bus
// plan and backend, real-time settings, supervisor limits, control socket, telemetry. Loaded and
// validated completely before anything starts: every error names the file, the key, the value and
// what was expected; unknown keys are errors.

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "daemon/supervisor.hpp"

namespace comand::daemon {

enum class Backend : std::uint8_t {
  kInprocSim,  // the Bullet simulator in this process, drives emulated on in-process CAN buses
  kSocketCan,  // Linux SocketCAN (the robot, or coman-sim over vcan)
};

[[nodiscard]] const char* to_string(Backend b) noexcept;

struct RealtimeConfig {
  int priority = 80;  // SCHED_FIFO priority of the RT thread (0: normal scheduling)
  int cpu = -1;       // CPU affinity of the RT thread (-1: any)
  bool lock_memory = true;
};

struct DampingConfig {
  double kd_nm_s_rad = 2.0;    // τ = −kd q̇ in damping
  double max_torque_nm = 10.0; // |τ| limit in damping
};

struct SocketConfig {
  std::filesystem::path path = "/run/comand/comand.sock";
  mode_t mode = 0660;
  std::optional<std::string> group;  // group name owning the socket (peer access by group)
  int max_clients = 16;              // general connections; estop/status keep reserved slots
  int read_timeout_ms = 5000;        // a started request line must be complete within this
  int write_timeout_ms = 5000;       // pending output must make progress within this
  int idle_timeout_ms = 60000;       // a connection without requests is closed after this
};

// Files `comanctl gains save/load` may touch (daemon/control_files.hpp, docs/safety.md).
struct GainsFilesConfig {
  // Absolute, normalised. Default (key absent): the directory of controller_params, if any.
  std::vector<std::filesystem::path> directories;
  std::size_t max_bytes = std::size_t{256} * 1024;
};

struct TelemetryConfig {
  bool enabled = true;
  std::filesystem::path directory = "/var/log/comand";
  std::size_t max_file_mb = 64;
  int max_files = 5;
  int decimation = 10;  // write every n-th cycle
};

// Test seams of a running daemon (docs/safety.md "Fault injection"). Never enable on a robot.
struct TestingConfig {
  // `comanctl fault ...` may inject drive faults, silenced nodes, bus-off and IMU errors into the
  // HAL's view of the buses. Off: the request is refused and the HAL talks to the buses directly.
  bool fault_injection = false;
};

// The live view (daemon/web/, docs/viewer.md): HTTP + Foxglove WebSocket on its own thread.
struct ViewerConfig {
  bool enabled = false;
  std::string address = "127.0.0.1";  // a non-loopback address requires a token
  int port = 8765;                    // 0: any free port (tests)
  std::string token;                  // required in every request when set ("" = none)
  bool read_only = false;             // observers: status and gains reading, estop only
  std::filesystem::path web_root;     // the page (web/ with node_modules); required when enabled
  double rate_hz = 50.0;              // state, transforms and scene sent to each client
  int max_clients = 8;
};

// True for 127.0.0.0/8, ::1 and "localhost".
[[nodiscard]] bool is_loopback_address(const std::string& address) noexcept;

struct DaemonConfig {
  std::filesystem::path source;
  std::filesystem::path robot;              // robot.yaml
  std::filesystem::path bus_plan;           // hal bus plan ("" = generated from the robot description)
  std::filesystem::path controller_params;  // optional gains file ("" = defaults); gains save target
  Backend backend = Backend::kInprocSim;
  std::filesystem::path scenario;           // kInprocSim: the simulated world
  std::map<std::string, std::string> interfaces;  // kSocketCan: bus name -> interface override
  double period_s = 0.001;
  std::int64_t read_timeout_us = 400;       // kSocketCan: longest wait for the cycle's TPDOs
  RealtimeConfig realtime;
  SupervisorLimits supervisor;
  bool auto_arm = true;                     // arm as soon as the drives are ready
  DampingConfig damping;
  SocketConfig socket;
  GainsFilesConfig gains_files;
  TelemetryConfig telemetry;
  TestingConfig testing;
  ViewerConfig viewer;
  std::string log_level = "info";
};

// Throws std::runtime_error "<origin>:<line>:<column>: key 'a.b' is given twice" for the first
// key that appears twice in one map, at any depth (yaml-cpp itself keeps the first silently).
void reject_duplicate_keys(const std::string& yaml_text, const std::filesystem::path& origin);

// Strict loader; paths are relative to the file. Throws std::runtime_error naming file/key/value.
[[nodiscard]] DaemonConfig load_daemon_config(const std::filesystem::path& file);
[[nodiscard]] DaemonConfig parse_daemon_config(const std::string& yaml_text,
                                               const std::filesystem::path& origin);

}  // namespace comand::daemon
