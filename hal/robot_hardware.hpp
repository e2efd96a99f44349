#pragma once
// RobotHardware: the CANopen master over the buses of a bus plan (ros2_control-style lifecycle).
//   configure()  boot every node (NMT reset, boot-up), check its device type by profile and its
//                identity (0x1018) against its EDS/DCF, configure heartbeats, SYNC counter, PDO
//                mappings and each joint's CiA 402 mode (CST 10, CSV 9, CSP 8) by SDO, then read
//                everything back; home the joints
//                that have a homing method (mode 6, by SDO) (throws on error)
//   activate()   NMT start, SYNC, drives to Operation Enabled via controlword (throws on error)
//   cycle        sync() -> [drives sample and answer] -> read() -> controller -> write()
//   deactivate() drives disabled, nodes back to pre-operational
// The cycle functions are noexcept and allocation-free; every fault becomes a typed HalEvent with
// a counter. The HAL reports; the supervisor decides how to react.

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/can_transport.hpp"
#include "hal/can_wait.hpp"
#include "hal/canopen.hpp"
#include "hal/cia402.hpp"
#include "hal/eds.hpp"
#include "hal/protocol.hpp"

namespace comand::hal {

enum class HalEventKind : std::uint8_t {
  kTpdoMissed,        // a TPDO expected this cycle did not arrive by the read deadline (value held)
  kNodeLost,          // tpdo_miss_limit consecutive misses: the node's data is no longer valid
  kNodeRecovered,     // a lost node's TPDOs are back (the fault stays latched in the supervisor)
  kHeartbeatTimeout,  // no heartbeat within heartbeat_timeout_ms
  kNmtStateChanged,   // heartbeat reports a state other than operational while active
  kNodeRebooted,      // unexpected boot-up message
  kEmcy,              // emergency message (code = error code | register << 16)
  kDriveFault,        // statusword entered Fault Reaction Active / Fault
  kDriveDisabled,     // drive left Operation Enabled without a fault (e.g. quick stop)
  kBusOff,
  kErrorPassive,
  kBusRestarted,
  kRxOverflow,        // frames lost in the receive path (code = count)
  kTxDropped,         // transmit queue full: a command frame was dropped, not queued
  kMalformedFrame,    // wrong length/content or unexpected COB-ID (rate-limited; counter counts all)
  kInvalidTorque,     // a non-finite torque was handed to write(): zero torque sent instead
  kCount
};
[[nodiscard]] const char* to_string(HalEventKind k) noexcept;
inline constexpr std::size_t kHalEventKinds = static_cast<std::size_t>(HalEventKind::kCount);

struct HalEvent {
  HalEventKind kind = HalEventKind::kMalformedFrame;
  std::int16_t bus = -1;
  std::int16_t joint = -1;  // joint index in plan order, -1 for bus-level events, kImuJoint for the IMU, other_node_ref(k)
  std::uint8_t node = 0;
  std::uint32_t code = 0;   // kind-specific detail
  std::uint64_t cycle = 0;
};
inline constexpr std::int16_t kImuJoint = -2;
// The joint reference of plan.nodes[k] (role other) in events and fault status: -3 - k.
[[nodiscard]] constexpr std::int16_t other_node_ref(int k) noexcept { return static_cast<std::int16_t>(-3 - k); }
// plan.nodes index of a joint reference, -1 if it is no other node.
[[nodiscard]] constexpr int other_node_index(int ref) noexcept { return ref <= -3 ? -3 - ref : -1; }

// The mapped TPDO data of one other node (plan.nodes[k]), in the order of
// OtherNodeConfig::values: integers as their value, REAL32 as the float.
struct OtherNodeData {
  std::array<double, kMaxOtherNodeValues> value{};
  std::uint8_t count = 0;  // mapped values
  // Its outputs (RPDO, OtherNodeConfig::outputs order): the values the master sends now.
  std::array<double, kMaxOtherNodeOutputs> output{};
  std::uint8_t output_count = 0;
  bool fresh = false;      // its TPDOs arrived this cycle
  bool valid = false;      // data seen since activation and the node not lost
  bool error = false;      // its last EMCY reported an error (cleared by EMCY 0x0000 or boot-up)
};

// What the controller reads each cycle. Sized by RobotHardware::make_state().
struct HardwareState {
  std::vector<double> position_rad;
  std::vector<double> velocity_rad_s;
  std::vector<double> torque_nm;
  std::vector<std::uint8_t> fresh;        // 1 if the joint's TPDO arrived this cycle
  std::vector<std::uint8_t> valid;        // 0 once the node is lost (values held)
  // 1 while the joint's data is current: its last expected TPDO arrived (0 from the first missed
  // TPDO, before the node is declared lost: position and velocity are then held, stale values).
  std::vector<std::uint8_t> current;
  std::vector<cia402::State> drive_state;
  std::array<double, 4> imu_orientation_wxyz{1.0, 0.0, 0.0, 0.0};
  std::array<double, 3> imu_angular_velocity_rad_s{};
  std::array<double, 3> imu_acceleration_m_s2{};
  // Per axis: the acceleration sample is at the end of the PDO's int16 range (clipped: the true
  // value is at least that large).
  std::array<bool, 3> imu_acceleration_saturated{};
  bool imu_fresh = false;
  bool imu_valid = false;
  std::vector<OtherNodeData> nodes;  // plan.nodes order
  std::uint64_t cycle = 0;
};

// The persistent fault conditions of the HAL, level-triggered: each is set for as long as its
// cause is present (a drive in Fault until reset, a lost node until its TPDOs are back, a missing
// heartbeat until one arrives, a bus off until it restarted, an IMU that reported an error by
// EMCY until it reports "no error" or boots). Plan joint index of the first affected node, -1 if
// none or bus level, kImuJoint for the IMU.
struct HalFaultStatus {
  bool drive_fault = false;
  bool node_lost = false;
  bool heartbeat_timeout = false;
  bool bus_off = false;
  bool imu_fault = false;
  bool node_fault = false;  // an other node (plan.nodes) reported an error by EMCY
  std::int16_t joint = -1;  // other nodes: other_node_ref(k)
  [[nodiscard]] bool any() const noexcept {
    return drive_fault || node_lost || heartbeat_timeout || bus_off || imu_fault || node_fault;
  }
};

enum class CycleStatus : std::uint8_t {
  kOk,
  kIncomplete,  // at least one expected TPDO missing (events raised)
  kFault,       // a latched fault is present (drive fault, lost node, bus-off)
  kNotActive,   // called outside the active lifecycle state
};

struct RobotHardwareOptions {
  // Time source in ns (monotonic); the default is CLOCK_MONOTONIC. Lockstep tests pass a manual clock.
  std::function<std::int64_t()> clock;
  // Called while configure()/activate()/deactivate() wait for replies, and once per activation
  // cycle right after sync(). Lockstep: advance the clock and run the emulation. Real time: pace.
  std::function<void()> wait_hook;
  // Longest time read() waits for the expected TPDOs of the cycle (0 = take what is there). Real
  // (steady-clock) time, also when `clock` is simulated.
  std::int64_t read_timeout_ns = 0;
  int activation_max_cycles = 500;
};

class RobotHardware {
 public:
  // buses: one transport per plan bus, same order, owned by the caller. Refuses a plan whose
  // worst-case bus load exceeds 100 % (std::runtime_error) and logs the load of every bus.
  RobotHardware(BusPlan plan, std::vector<CanTransport*> buses, RobotHardwareOptions options = {});

  // Lifecycle (not real-time; throw std::runtime_error naming bus, node, joint, object and reason).
  void configure();
  void activate();
  void deactivate();

  [[nodiscard]] HardwareState make_state() const;

  // Cycle (noexcept, allocation-free).
  [[nodiscard]] CycleStatus sync() noexcept;
  [[nodiscard]] CycleStatus read(HardwareState& out) noexcept;
  // A non-finite torque is never sent: the joint gets zero torque and kInvalidTorque is raised.
  // CSP/CSV joints (JointConfig::mode) get their target from position_rad / velocity_rad_s (plan
  // order, like torque_nm), and with JointConfig::torque_feedforward torque_nm as the torque
  // offset 0x60B2 (0 until Operation Enabled, clamped like a CST torque): while a drive is not Operation Enabled a CSP target is its actual
  // position (no jump at enable); a CSP joint without a target (span too short) or with a
  // non-finite one holds its last target, a CSV joint gets 0 (non-finite targets also raise
  // kInvalidTorque, code 1 position, 2 velocity). write(torque) = write(torque, {}, {}).
  [[nodiscard]] CycleStatus write(std::span<const double> torque_nm) noexcept { return write(torque_nm, {}, {}); }
  [[nodiscard]] CycleStatus write(std::span<const double> torque_nm, std::span<const double> position_rad,
                                  std::span<const double> velocity_rad_s) noexcept;
  // True when this cycle's write() (after sync()) sends joint `joint`'s command (plan order): a
  // joint with rate_divider n is commanded in one cycle of n, and its drive keeps the last command
  // in between. False for an unknown joint. noexcept, allocation-free.
  [[nodiscard]] bool joint_commanded_in_cycle(int joint) const noexcept;
  // The fault conditions present after the last read() (noexcept, allocation-free).
  [[nodiscard]] HalFaultStatus fault_status() const noexcept;
  // Output `output` of plan.nodes[node] (its rpdo, OtherNodeConfig::outputs order) carries `raw`
  // from the next write() on, in every cycle of the node's slot, until set again; `value` is what
  // read() reports in OtherNodeData::output. Validate first with resolve_output() (bus_plan.hpp):
  // this only refuses (false) indices that do not exist. noexcept, allocation-free: callable from
  // the control cycle.
  bool set_output(int node, int output, std::uint32_t raw, double value) noexcept;

  // Commands taking effect with the next write().
  void request_fault_reset() noexcept;  // every drive in Fault gets a reset edge; lost flags clear on data
  void quick_stop() noexcept;           // CiA 402 quick stop on every drive
  void enable() noexcept;               // goal Operation Enabled on every drive
  // Switch a joint's mode of operation (CiA 402 0x6060: CSP 8, CSV 9, CST 10) in a defined state:
  // configured and not active (after configure() or deactivate(): the drives disabled, the nodes
  // pre-operational). Checks the drive's EDS (0x6502, RPDO objects) and the bus load with the new
  // RPDO, then remaps the joint's RPDO1 and writes 0x6060 by SDO and reads both back. Throws
  // std::runtime_error naming the joint and the reason; a failed SDO leaves the hardware
  // unconfigured (configure() again).
  void set_joint_mode(int joint, std::int8_t mode);
  [[nodiscard]] std::int8_t joint_mode(int joint) const noexcept;
  // Position actual value (0x6064, counts) of every drive read by SDO, plan order: configured and
  // not active (calibration, hal/calibration.hpp: the drives stay disabled). Throws naming the node.
  [[nodiscard]] std::vector<std::int32_t> read_position_counts();

  // Fault injection (tests, HIL drills): stop / resume the master's own heartbeat.
  void set_master_heartbeat(bool on) noexcept { master_heartbeat_on_ = on; }

  [[nodiscard]] bool poll_event(HalEvent& out) noexcept;
  [[nodiscard]] std::uint64_t event_count(HalEventKind k) const noexcept {
    return event_counts_[static_cast<std::size_t>(k)];
  }
  [[nodiscard]] std::uint64_t events_dropped() const noexcept { return events_dropped_; }
  [[nodiscard]] const BusPlan& plan() const noexcept { return plan_; }
  [[nodiscard]] const std::vector<BusLoad>& bus_loads() const noexcept { return loads_; }
  [[nodiscard]] bool active() const noexcept { return active_; }
  [[nodiscard]] std::uint64_t cycle() const noexcept { return cycle_; }
  // The accessors below take a joint index, kImuJoint for the IMU or other_node_ref(k) for
  // plan.nodes[k].
  // Manufacturer device name (0x1008) a joint's node (kImuJoint: the IMU) reported at boot.
  [[nodiscard]] std::string device_name(int joint) const;
  // Last EMCY of a joint (kImuJoint for the IMU), for the supervisor's text (emcy_code_text()).
  [[nodiscard]] canopen::Emcy last_emcy(int joint) const noexcept;
  // Cycles in which a joint's node (kImuJoint: the IMU) was expected to send its TPDOs and at
  // least one had not arrived by the read deadline (one kTpdoMissed event each), since construction.
  [[nodiscard]] std::uint64_t tpdo_misses(int joint) const noexcept;

 private:
  struct Node {
    int bus = 0;
    std::uint8_t id = 0;
    int joint = -1;  // -1: IMU or other node
    int other = -1;  // plan.nodes index of an other node
    [[nodiscard]] bool is_imu() const noexcept { return joint < 0 && other < 0; }
    [[nodiscard]] std::int16_t ref() const noexcept {
      return joint >= 0 ? static_cast<std::int16_t>(joint) : other >= 0 ? other_node_ref(other) : kImuJoint;
    }
    int divider = 1;
    int phase = 0;
    protocol::PdoSet pdos;
    std::array<std::uint32_t, 3> tpdo_cob{};
    std::uint8_t expected_mask = 0;
    std::uint8_t received_mask = 0;
    int misses = 0;                // consecutive, for tpdo_miss_limit
    std::uint64_t tpdo_misses = 0;  // total (tpdo_misses())
    bool lost = false;
    std::int64_t last_heartbeat_ns = 0;
    bool heartbeat_timed_out = false;
    bool emcy_active = false;  // the last EMCY reported an error (cleared by code 0 or boot-up)
    canopen::NmtState nmt = canopen::NmtState::kBootUp;
    bool booted = false;
    canopen::Emcy last_emcy;
    std::uint16_t statusword = 0;
    cia402::State state = cia402::State::kUnknown;
    cia402::DriveSequencer seq;
    cia402::JointScaling scaling;
    std::int16_t max_permille = 1000;
    std::int32_t pos = 0, vel = 0;
    std::int16_t tq = 0;
    std::int8_t mode = cia402::kModeCyclicSyncTorque;  // joints: CSP, CSV or CST
    bool torque_offset = false;   // CSP/CSV: RPDO1 carries the torque feed-forward 0x60B2
    std::int32_t target_pos = 0;  // CSP: last target sent, counts
    bool pos_seen = false;        // a TPDO with the position arrived since activation
    std::array<std::int16_t, 10> imu_raw{};
    // Other nodes: decoded values (TPDO order), their data types, the first value of each TPDO.
    std::array<double, kMaxOtherNodeValues> values{};
    std::array<std::uint16_t, kMaxOtherNodeValues> value_types{};
    std::array<std::uint8_t, 3> first_value{};
    // Other nodes' outputs (their RPDO): the raw bits sent and the value they stand for.
    std::array<std::uint32_t, kMaxOtherNodeOutputs> out_raw{};
    std::array<double, kMaxOtherNodeOutputs> out_value{};
    // Send on change (OtherNodeConfig::rpdo_refresh_ms > 0): the refresh period in cycles, what the
    // last RPDO sent carried and in which cycle; rpdo_sent false = send at the next slot.
    std::uint64_t refresh_cycles = 0;
    std::array<std::uint32_t, kMaxOtherNodeOutputs> sent_raw{};
    std::uint64_t last_rpdo_cycle = 0;
    bool rpdo_sent = false;
    bool data_seen = false;
    std::uint64_t malformed_last_cycle = 0;
    canopen::SdoClient sdo;
    int sdo_retries = 0;
    std::shared_ptr<const eds::DeviceDescription> eds;
    std::string device_name;  // 0x1008 as read at boot (empty if the EDS has none)
    std::uint32_t read_value = 0;  // the last SdoStep::Op::kRead
  };
  // One SDO transfer of the boot script. kCheck compares (value & mask) and names `what`.
  struct SdoStep {
    // kWaitHoming: read the statusword until homing attained (bit 12) or error (bit 13), at most
    // `value` ms.
    // kRead: store the value read in the node's read_value.
    enum class Op : std::uint8_t { kWrite, kVerify, kCheck, kReadString, kWaitHoming, kRead } op = Op::kWrite;
    std::uint16_t index = 0;
    std::uint8_t sub = 0;
    std::uint32_t value = 0;
    std::uint8_t size = 0;
    std::uint32_t mask = 0xFFFFFFFFU;
    std::string what;  // kCheck: e.g. "identity 0x1018:02 (product code) from EDS x.eds"
    std::string hint;  // appended to an abort or timeout: what to do about it
    SdoStep(Op o, std::uint16_t i, std::uint8_t s, std::uint32_t v, std::uint8_t sz, std::uint32_t m = 0xFFFFFFFFU,
            std::string w = {}, std::string h = {})
        : op(o), index(i), sub(s), value(v), size(sz), mask(m), what(std::move(w)), hint(std::move(h)) {}
  };

  std::int64_t now() const noexcept;
  void wait_step();
  void emit(HalEventKind k, int bus, const Node* n, std::uint32_t code) noexcept;
  void handle_frame(int bus, const CanFrame& f) noexcept;
  void handle_tpdo(Node& n, int which, const CanFrame& f) noexcept;
  void handle_bus_events() noexcept;
  void malformed(int bus, Node* n, std::uint32_t code) noexcept;
  [[nodiscard]] bool active_in_cycle(const Node& n) const noexcept;
  [[nodiscard]] bool cycle_complete() const noexcept;
  void receive_all(std::int64_t wait_ns) noexcept;
  // send_sync: SYNC at the plan's rate while the scripts run (homing).
  void run_sdo_script(const std::vector<std::vector<SdoStep>>& scripts, bool send_sync = false);
  void add_identity_checks(const Node& n, std::vector<SdoStep>& steps) const;
  // RPDO1 (disabled, mapped, parameters, enabled) and a drive's 0x6060: writes into c, read-backs into v.
  void add_rpdo_and_mode(const Node& n, std::vector<SdoStep>& c, std::vector<SdoStep>& v) const;
  [[nodiscard]] std::string describe(const Node& n) const;
  [[nodiscard]] const Node* node_of(int ref) const noexcept;

  BusPlan plan_;
  std::vector<CanTransport*> buses_;
  CanWaitSet wait_set_;  // one ppoll over every bus when all are SocketCAN
  RobotHardwareOptions options_;
  std::vector<BusLoad> loads_;
  std::vector<Node> nodes_;
  std::vector<std::array<std::int16_t, 128>> by_id_;  // bus -> node id -> index in nodes_
  int imu_index_ = -1;
  std::array<HalEvent, 256> events_{};
  std::size_t ev_head_ = 0, ev_size_ = 0;
  std::array<std::uint64_t, kHalEventKinds> event_counts_{};
  std::uint64_t events_dropped_ = 0;
  std::vector<std::uint8_t> bus_off_;
  std::vector<std::uint64_t> bus_malformed_last_cycle_;
  std::uint64_t cycle_ = 0;
  std::uint8_t sync_counter_ = 0;  // 1..240 of the current cycle
  bool configured_ = false;
  bool active_ = false;
  bool master_heartbeat_on_ = true;
  std::int64_t next_master_heartbeat_ns_ = 0;
};

}  // namespace comand::hal
