#pragma once
// Bus plan (config/hal/*.yaml): buses, and for each joint its bus, node id, scaling and rate; the
// IMU node; timing of heartbeats, RPDO deadlines and TPDO deadlines. Loading validates every value
// and throws std::runtime_error naming the file, key, value and what was expected. The worst-case
// load of each bus (docs/can-protocol.md, "Bus load") is computed here.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "hal/canopen.hpp"
#include "hal/cia402.hpp"
#include "hal/eds.hpp"
#include "hal/protocol.hpp"

namespace comand::hal {

struct BusConfig {
  std::string name;            // plan-local name joints refer to
  std::string interface;       // SocketCAN interface ("can0", "vcan0")
  double bitrate = 1e6;        // nominal (arbitration) bit rate, bit/s
  double data_bitrate = 0.0;   // CAN FD data-phase bit rate, bit/s; 0 = classic CAN
  [[nodiscard]] bool fd() const noexcept { return data_bitrate > 0.0; }
};

struct JointConfig {
  std::string name;
  int bus = 0;                 // index into BusPlan::buses
  std::uint8_t node = 0;       // CANopen node id 1..127
  cia402::JointScaling scaling;
  double max_torque_nm = 0.0;  // written to 0x6072 (joint side)
  int rate_divider = 1;        // TPDO/RPDO every n-th SYNC (CANopen transmission type n)
  int phase = 0;               // SYNC slot 0..n-1 assigned by plan_phases()
  // CiA 402 mode of operation (key mode: cst, csv, csp): cyclic synchronous torque (the
  // controller's torque), velocity or position (the drive's own loop follows a target velocity /
  // position). It decides RPDO1's target object (hal/protocol.hpp).
  std::int8_t mode = cia402::kModeCyclicSyncTorque;
  // CSP/CSV only (key torque_feedforward): RPDO1 also carries the torque offset 0x60B2, the
  // controller's torque as feed-forward to the drive's own loop (write()'s torque_nm).
  bool torque_feedforward = false;
  // Device description (EDS or DCF, key 'eds'; default: the plan's drive_eds, else the built-in
  // generic CiA 402 drive). Never null after parsing.
  std::shared_ptr<const eds::DeviceDescription> eds;
  // CiA 402 homing at boot (key homing: {method, offset_counts}) for incremental encoders:
  // method 0 = none (absolute encoder, offset_rad only). The drive's position after homing is
  // offset_counts (0x607C); offset_rad is the joint angle at count 0 as always.
  int homing_method = 0;
  std::int32_t home_offset_counts = 0;
  int homing_timeout_ms = 5000;
  // Homing speeds and acceleration (keys homing.speed_switch_rad_s, speed_zero_rad_s,
  // acceleration_rad_s2), joint side, written to 0x6099:01/:02 and 0x609A in counts/s and
  // counts/s²; 0 = not written (the drive's own values, e.g. its DCF's).
  double homing_speed_switch_rad_s = 0.0;
  double homing_speed_zero_rad_s = 0.0;
  double homing_acceleration_rad_s2 = 0.0;
  int sdo_timeout_ms = 50;     // per node (key sdo_timeout_ms, default: the plan's)
  int sdo_retries = 2;         // SDO requests repeated after a timeout (default: the plan's)
};

struct ImuConfig {
  bool present = false;
  std::string name = "imu";
  int bus = 0;
  std::uint8_t node = 0;
  int rate_divider = 1;
  int phase = 0;
  std::shared_ptr<const eds::DeviceDescription> eds;  // default: the built-in generic IMU
  int sdo_timeout_ms = 50;
  int sdo_retries = 2;
};

// A node that is neither a drive nor the IMU (role "other", plan key `nodes`): an I/O module, a
// force/torque sensor, a battery monitor, ... It is booted like the others (identity and device
// type by profile against its EDS/DCF, heartbeat, TPDO mapping written by SDO and read back),
// monitored (heartbeat, TPDO deadlines, EMCY) and its mapped TPDO data is published in
// HardwareState::nodes. No RPDO, no CiA 402 state machine.
struct OtherNodeConfig {
  std::string name;
  int bus = 0;
  std::uint8_t node = 0;
  int rate_divider = 1;
  int phase = 0;
  std::shared_ptr<const eds::DeviceDescription> eds;  // required (key eds)
  // TPDO1..n mappings (key tpdos: a list of lists of "0xIIII:SS"; sizes from the EDS).
  std::vector<canopen::PdoMapping> tpdos;
  // Every mapped entry in TPDO order (the order of HardwareState::nodes[k].value): its EDS name,
  // data type and "0xIIII:SS".
  struct Value {
    std::string name;
    std::string object;
    std::uint16_t data_type = 0;
  };
  std::vector<Value> values;
  // RPDO1 (key rpdo: a list of objects "0xIIII:SS", sizes from the EDS): the node's outputs (a
  // digital output block, an LED, a gripper setpoint), written by the master in every cycle of
  // the node's SYNC slot (synchronous, applied by the node at the next SYNC). count 0: no RPDO.
  canopen::PdoMapping rpdo;
  // Every RPDO entry in mapping order (the order of RobotHardware::set_output and of
  // OtherNodeData::output): name, "0xIIII:SS", data type, the range a value must lie in (the
  // EDS's LowLimit/HighLimit where given, else the data type's) and the value sent until the
  // first set_output (the EDS's DefaultValue, else 0).
  struct Output {
    std::string name;
    std::string object;
    std::uint16_t index = 0;
    std::uint8_t sub = 0;
    std::uint16_t data_type = 0;
    double min = 0.0, max = 0.0;
    double initial = 0.0;
  };
  std::vector<Output> outputs;
  // Key rpdo_refresh_ms: 0 (default) = RPDO1 in every cycle of the node's SYNC slot; N > 0 = send
  // on change: in the first slot cycle after an output changed, else once N ms have passed since
  // the last one (a frame lost on the wire is repaired within N ms, the node's deadline
  // monitoring sees the master alive).
  int rpdo_refresh_ms = 0;
  int sdo_timeout_ms = 50;
  int sdo_retries = 2;
};
// Mapped values of one other node at most (3 TPDOs of 8 one-byte objects on classic CAN; on CAN
// FD the plan refuses more).
inline constexpr std::size_t kMaxOtherNodeValues = 24;
// Mapped outputs of one other node at most (one RPDO of 8 one-byte objects on classic CAN).
inline constexpr std::size_t kMaxOtherNodeOutputs = 8;

struct BusPlan;
// An output of an other node resolved and checked for RobotHardware::set_output.
struct OutputTarget {
  int node = -1;         // plan.nodes index
  int output = -1;       // OtherNodeConfig::outputs index
  std::uint32_t raw = 0; // the bits the RPDO carries (two's complement; REAL32 as the float's bits)
  double value = 0.0;    // the value as given (integers exact)
};
// "Set output `object` ("0xIIII:SS") of node `node` (a plan.nodes name) to `value`": throws
// std::invalid_argument naming what is wrong: an unknown node (or a drive/IMU name), an object the
// node's EDS does not have, a read-only object, an object the plan does not map in the node's
// rpdo, a value outside its range or not an integer for an integer type, a non-finite value.
[[nodiscard]] OutputTarget resolve_output(const BusPlan& plan, const std::string& node, const std::string& object,
                                          double value);
// The RPDO bits of a value of an EDS data type (integers rounded, REAL32 as float).
[[nodiscard]] std::uint32_t encode_output(std::uint16_t data_type, double value) noexcept;

struct BusPlan {
  std::string source;                 // file the plan came from (for messages)
  double cycle_rate_hz = 1000.0;      // SYNC rate
  int heartbeat_producer_ms = 100;    // 0x1017 of every node
  int heartbeat_timeout_ms = 250;     // consumer: node lost if silent this long
  int rpdo_timeout_ms = 20;           // drive faults (EMCY 0x8250) without RPDO this long
  // The master's own heartbeat (node protocol::kMasterNodeId) every this many ms on every bus;
  // 0 = none. Each drive consumes it (0x1016) and reacts after master_heartbeat_timeout_ms of
  // silence as its abort-connection option 0x6007 says (fault, EMCY 0x8130).
  int master_heartbeat_ms = 0;
  int master_heartbeat_timeout_ms = 0;
  int tpdo_miss_limit = 5;            // consecutive missed TPDO deadlines before the node is lost
  int sdo_timeout_ms = 50;            // default of every node's SDO timeout
  int sdo_retries = 2;                // default of every node's SDO retries after a timeout
  int boot_timeout_ms = 2000;         // NMT reset to boot-up message
  std::vector<BusConfig> buses;
  std::vector<JointConfig> joints;
  ImuConfig imu;
  std::vector<OtherNodeConfig> nodes;  // role "other" (key nodes)
  // Calibrated offsets (key offsets_file, relative to the plan; hal/calibration.hpp): they replace
  // the offset_rad of the joints they list. Empty: none.
  std::filesystem::path offsets_file;

  [[nodiscard]] int bus_index(const std::string& name) const noexcept;
};

// The TPDOs of an other node as the HAL configures them.
[[nodiscard]] protocol::PdoSet other_node_pdos(const OtherNodeConfig& c);

// Parse a plan from YAML text; `source` names it in error messages (and EDS paths are relative to
// its folder). Loads every node's EDS/DCF and checks it offers what the plan needs
// (check_node_description). Assigns phases.
[[nodiscard]] BusPlan parse_bus_plan(const std::string& yaml_text, const std::string& source);
[[nodiscard]] BusPlan load_bus_plan(const std::filesystem::path& file);

// Assign each divided node the SYNC slot that minimises the bus's worst cycle (greedy, in plan
// order). parse_bus_plan() calls it.
void plan_phases(BusPlan& plan);

struct BusLoad {
  std::string bus;
  double peak = 0.0;      // worst single SYNC period: bus time / period (1.0 = 100 %)
  double average = 0.0;   // long-run average utilisation
  int worst_cycle = 0;    // SYNC counter slot (0-based) of the peak
  int nodes = 0;
};
// Worst-case load of every bus (bit stuffing included): in the worst SYNC slot, the SYNC, every
// TPDO and RPDO of the nodes active in that slot, plus one maximal classic 8-byte frame of
// acyclic traffic (an EMCY, SDO or heartbeat). The average adds every heartbeat at its rate.
[[nodiscard]] std::vector<BusLoad> compute_bus_loads(const BusPlan& plan);

inline constexpr double kBusLoadWarn = 0.70;
inline constexpr double kBusLoadLimit = 1.00;

// Human-readable table, one line per bus ("bus legs_l (vcan0) 1000/5000 kbit/s: peak 41.2 % ...").
[[nodiscard]] std::string format_bus_loads(const std::vector<BusLoad>& loads, const BusPlan& plan);
// Throws std::runtime_error naming the bus, its load and the plan file if any peak exceeds 100 %.
// Returns the warning lines of buses above 70 % (empty if none).
[[nodiscard]] std::vector<std::string> check_bus_loads(const std::vector<BusLoad>& loads,
                                                       const BusPlan& plan);

}  // namespace comand::hal
