#pragma once
// Emulated CANopen nodes on a CAN transport, exactly as docs/can-protocol.md specifies: boot-up,
// NMT, an SDO server (expedited, segmented and block) whose object dictionary is the node's EDS
// (hal/eds.hpp: which objects and sub-indices exist, their access, PDO mappability, defaults,
// identity, number of PDOs), heartbeat producer, SYNC-driven TPDOs (with
// transmission type n and SYNC start values), synchronous RPDOs applied at the next SYNC, RPDO
// deadline monitoring (timeout -> fault + EMCY 0x8250) and injectable faults.
// EmulatedDrive is a CiA 402 drive in cyclic synchronous torque mode; EmulatedImu the IMU node.
// Everything after construction is noexcept and allocation-free.

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "hal/can_transport.hpp"
#include "hal/canopen.hpp"
#include "hal/cia402.hpp"
#include "hal/eds.hpp"
#include "sim/drives/joint_physics_port.hpp"

namespace comand::sim {

// Faults a test (or a scenario) can inject into a node.
struct NodeFaults {
  bool silent = false;             // powered off / cable cut: transmits and hears nothing
  bool heartbeat_stopped = false;  // heartbeat producer dead, everything else alive
  int drop_tpdos = 0;              // skip the next n TPDO transmissions
  int malformed_tpdos = 0;         // send the next n TPDOs with a wrong length
  int drop_rpdos = 0;              // lose the next n RPDOs received (a frame lost on the wire)
};

struct NodeCounters {
  std::uint64_t sdo_requests = 0;
  std::uint64_t sdo_aborts = 0;
  std::uint64_t tpdos_sent = 0;
  std::uint64_t rpdos_received = 0;
  std::uint64_t rpdo_length_errors = 0;
  std::uint64_t emcys_sent = 0;
  std::uint64_t heartbeats_sent = 0;
  std::uint64_t heartbeats_lost = 0;  // consumer timeouts (0x1016)
  std::uint64_t boots = 0;
  std::uint64_t syncs = 0;
};

class EmulatedNode {
 public:
  static constexpr int kMaxTpdos = 3;
  // od: the node's object dictionary (EDS/DCF); 0x1000 gives the device type. Objects the EDS
  // lists but the emulation has no behaviour for are plain parameters (read/write per access).
  EmulatedNode(hal::CanTransport& bus, std::uint8_t node_id, std::shared_ptr<const hal::eds::DeviceDescription> od);
  virtual ~EmulatedNode() = default;
  EmulatedNode(const EmulatedNode&) = delete;
  EmulatedNode& operator=(const EmulatedNode&) = delete;

  // Power on (or power cycle): application and communication reset, boot-up message.
  void power_on(std::int64_t now_ns) noexcept;
  // Any frame from the bus except SYNC (the network calls on_sync for those).
  void on_frame(const hal::CanFrame& f, std::int64_t now_ns) noexcept;
  // A SYNC with the given counter (0 = none). Latches RPDO data, then transmits due TPDOs.
  void on_sync(std::uint8_t counter, std::int64_t now_ns) noexcept;
  // Time-driven duties: heartbeat, RPDO deadline monitoring.
  void poll(std::int64_t now_ns) noexcept;

  [[nodiscard]] std::uint8_t node_id() const noexcept { return id_; }
  [[nodiscard]] hal::canopen::NmtState nmt_state() const noexcept { return nmt_; }
  [[nodiscard]] const NodeCounters& counters() const noexcept { return counters_; }
  [[nodiscard]] std::uint8_t error_register() const noexcept { return error_register_; }
  [[nodiscard]] const hal::eds::DeviceDescription& object_dictionary() const noexcept { return *od_; }
  NodeFaults faults;
  // Segments per sub-block this server accepts in a block download (1..127).
  std::uint8_t sdo_block_size = hal::canopen::kSdoMaxBlockSize;

 protected:
  // Application objects (profile area). Return 0 or an SDO abort code.
  virtual std::uint32_t read_app(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                                 std::uint8_t& size) noexcept = 0;
  virtual std::uint32_t write_app(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                                  std::uint8_t size) noexcept = 0;
  [[nodiscard]] virtual bool tpdo_mappable(const hal::canopen::PdoEntry& e) const noexcept = 0;
  [[nodiscard]] virtual bool rpdo_mappable(const hal::canopen::PdoEntry& e) const noexcept = 0;
  // Value of a mapped object for a TPDO (raw bits).
  [[nodiscard]] virtual std::uint32_t tpdo_value(std::uint16_t index, std::uint8_t sub) const noexcept = 0;
  // A received RPDO's object value, latched until the next SYNC.
  virtual void rpdo_value(std::uint16_t /*index*/, std::uint8_t /*sub*/, std::uint32_t /*value*/) noexcept {}
  // Called at every SYNC before TPDOs go out; new_rpdo tells whether an RPDO arrived since the last.
  virtual void on_sync_app(bool /*new_rpdo*/) noexcept {}
  virtual void on_reset_app() noexcept {}
  // Called when RPDO deadline monitoring expires.
  virtual void on_rpdo_timeout() noexcept {}
  // Called when the consumed heartbeat (0x1016) stopped for its consumer time.
  virtual void on_heartbeat_lost() noexcept {}

  void send_emcy(std::uint16_t code, std::uint8_t error_register) noexcept;
  bool send(const hal::CanFrame& f) noexcept;
  // The value of an EDS parameter the emulation has no behaviour for (0 if absent).
  [[nodiscard]] std::uint32_t parameter(std::uint16_t index, std::uint8_t sub) noexcept;
  [[nodiscard]] bool operational() const noexcept { return nmt_ == hal::canopen::NmtState::kOperational; }
  // The current value of an EDS entry without emulated behaviour (0 if absent), and setting it
  // (false if the EDS has no such numeric entry).
  [[nodiscard]] std::uint32_t parameter_value(std::uint16_t index, std::uint8_t sub) const noexcept;
  bool set_parameter(std::uint16_t index, std::uint8_t sub, std::uint32_t value) noexcept;

 private:
  void reset_communication() noexcept;
  void handle_sdo(const hal::CanFrame& f) noexcept;
  std::uint32_t read_object(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                            std::uint8_t& size) noexcept;
  std::uint32_t write_object(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                             std::uint8_t size) noexcept;
  std::uint32_t write_mapping(hal::canopen::PdoMapping& m, const hal::canopen::PdoComm& c, bool tpdo,
                              std::uint8_t sub, std::uint32_t value) noexcept;
  void handle_rpdo(const hal::CanFrame& f, std::int64_t now_ns) noexcept;
  void send_tpdo(int i) noexcept;
  bool handle_segmented(const hal::canopen::SdoMessage& m) noexcept;
  [[nodiscard]] bool eds_mappable(const hal::canopen::PdoEntry& e, bool tpdo) const noexcept;

  // An EDS entry's value where the emulation has no behaviour for it (preallocated).
  struct Stored {
    std::uint16_t index = 0;
    std::uint8_t sub = 0;
    std::uint8_t size = 0;  // bytes; 0 = string
    hal::eds::Access access = hal::eds::Access::kRo;
    std::uint32_t value = 0;
    std::uint8_t str_len = 0;
    std::array<std::uint8_t, 64> str{};
  };
  Stored* stored(std::uint16_t index, std::uint8_t sub) noexcept;
  void reset_stored() noexcept;

  hal::CanTransport& bus_;
  std::uint8_t id_;
  std::shared_ptr<const hal::eds::DeviceDescription> od_;
  std::uint32_t device_type_;
  std::vector<Stored> stored_;
  std::vector<Stored> stored_defaults_;  // EDS values (ParameterValue, else DefaultValue)
  std::array<std::uint8_t, 8> tpdo_max_entries_{};  // mapping sub-indices the EDS offers
  std::uint8_t rpdo_max_entries_ = 0;
  // Segmented or block SDO transfer in progress (one at a time, as a CiA 301 server).
  static constexpr std::size_t kMaxString = 64;  // Stored::str
  struct Segmented {
    bool active = false;
    bool upload = false;
    bool toggle = false;
    std::uint16_t index = 0;
    std::uint8_t sub = 0;
    std::size_t len = 0, pos = 0;
    std::array<std::uint8_t, kMaxString + 7> data{};  // + the padding of a last block segment
    // Block transfer: phase, sub-block size, segments of the current sub-block in sequence.
    enum class Block : std::uint8_t { kNone, kUploadStart, kSubBlock, kEnd } block = Block::kNone;
    bool crc = false;         // both sides support CRC
    bool size_known = false;  // download: len is the announced size
    bool last_seen = false;   // download: the segment with c = 1 arrived
    std::uint8_t blksize = 0;
    std::uint8_t ackseq = 0;
  } seg_;
  bool handle_block(const hal::canopen::SdoMessage& m) noexcept;
  void send_sub_block() noexcept;
  hal::canopen::NmtState nmt_ = hal::canopen::NmtState::kBootUp;
  std::uint16_t heartbeat_ms_ = 0;
  std::uint8_t sync_overflow_ = 0;
  std::int64_t next_heartbeat_ns_ = 0;
  std::array<hal::canopen::PdoComm, kMaxTpdos> tpdo_comm_{};
  std::array<hal::canopen::PdoMapping, kMaxTpdos> tpdo_map_{};
  std::array<std::uint32_t, kMaxTpdos> tpdo_sync_count_{};
  hal::canopen::PdoComm rpdo_comm_{};
  hal::canopen::PdoMapping rpdo_map_{};
  bool rpdo_pending_ = false;
  bool rpdo_monitoring_ = false;
  std::int64_t last_rpdo_ns_ = 0;
  // Heartbeat consumer (0x1016 sub 1): the master's heartbeat, monitored from its first arrival.
  std::uint32_t consumer_ = 0;  // node << 16 | time_ms; 0 = off
  bool consumer_seen_ = false;
  std::int64_t consumer_last_ns_ = 0;
  bool powered_ = false;
  NodeCounters counters_;

 protected:
  std::uint8_t error_register_ = 0;
  std::int64_t sync_ns_ = 0;  // time of the SYNC being handled (set before on_sync_app)
  // RPDO1's transmission type (0x1400:2): 1..240 synchronous, 254/255 event-driven.
  [[nodiscard]] std::uint8_t rpdo_transmission_type() const noexcept { return rpdo_comm_.transmission_type; }
};

// CiA 402 servo drive: cyclic synchronous torque (mode 10), velocity (9) and position (8) and
// homing (6), as far as the EDS's 0x6502 offers them. Torque in per mille of the joint-side rated
// torque; position and velocity in encoder counts (hal::cia402::JointScaling). In CSV/CSP the
// drive's own loop runs at every SYNC on the state sampled there, gains from the EDS's 0x2300
// (per mille of rated torque per rad and per rad/s; defaults 100000, 1000, 1000):
//   CSP  torque = kp (target - q) - kd q'        CSV  torque = kv (target' - q')
// saturated at 0x6072. 0x6060 cannot change while Operation Enabled (abort 0x08000022).
struct DriveLoopGains {
  double kp_permille_per_rad = 100000.0;
  double kd_permille_per_rad_s = 1000.0;
  double kv_permille_per_rad_s = 1000.0;
  // 0x2300:04: CSP damps on (ff * target rate - measured velocity), the target's rate taken from
  // the last two targets latched (a drive interpolator's velocity feed-forward); default 0.
  double velocity_ff_permille = 0.0;
};
// What an emulated drive's homing (mode 6) finds on the machine: limit switches, a home switch
// and the encoder's index pulse, at joint angles as the physics gives them (NaN: not fitted).
// Switches are tested on the drive's raw encoder count at each SYNC (the count of the angle, with
// the drive's scaling): the negative limit switch is active at or below the count of
// negative_limit_rad, the positive one at or above that of positive_limit_rad; the home switch
// changes state at the count of home_switch_rad and is active above it for methods 3, 4, 19, 20
// (a positive home switch) and below it for 5, 6, 21, 22 (a negative one), as each method
// expects it wired. For methods 7-14 and 23-30 the home switch is a cam, active from the count
// of home_switch_rad up to that of home_switch_upper_rad (its lower and upper edge; not fitted
// unless both are set). The index pulse comes once per motor revolution, where the raw count
// modulo the counts per revolution is index_phase_counts.
struct HomingFixture {
  double negative_limit_rad = std::numeric_limits<double>::quiet_NaN();
  double positive_limit_rad = std::numeric_limits<double>::quiet_NaN();
  double home_switch_rad = std::numeric_limits<double>::quiet_NaN();
  double home_switch_upper_rad = std::numeric_limits<double>::quiet_NaN();
  bool index_pulse = true;
  std::int32_t index_phase_counts = 0;
};

class EmulatedDrive final : public EmulatedNode {
 public:
  // od: default the built-in generic CiA 402 drive (config/hal/eds/comand_cia402_drive.eds).
  EmulatedDrive(hal::CanTransport& bus, std::uint8_t node_id, const hal::cia402::JointScaling& scaling,
                std::shared_ptr<const hal::eds::DeviceDescription> od = nullptr);

  // Joint state at this SYNC (set by the network before on_sync).
  void set_sample(const JointSample& s) noexcept { sample_ = s; }
  // Torque the drive applies from this SYNC to the next, N·m (0 unless Operation Enabled, mode 10).
  [[nodiscard]] double applied_torque_nm() const noexcept { return applied_nm_; }
  [[nodiscard]] hal::cia402::State state() const noexcept { return sm_.state(); }
  [[nodiscard]] std::int8_t mode() const noexcept { return mode_; }
  // The torque offset 0x60B2 latched at the last SYNC (CSP/CSV feed-forward), per mille.
  [[nodiscard]] std::int16_t torque_offset_permille() const noexcept { return torque_offset_; }
  // The loop gains the drive uses now (EDS 0x2300, or what was written there by SDO).
  [[nodiscard]] DriveLoopGains loop_gains() noexcept;
  // Homing (mode 6) done since power-on: position actual = counts - home shift (incremental
  // encoder), so that the home position reads 0x607C (home offset). Methods 35 and 37 home on
  // the current position; 1, 2, 17, 18 (limit switch, with / without index pulse), 3-6, 19-22
  // (home switch) and 33, 34 (index pulse) move the joint: the drive's velocity loop (0x2300:03)
  // follows a speed ramped at 0x609A to 0x6099:01 while it searches a switch and to 0x6099:02
  // for the last approach and the index pulse, then stops. Statusword bits 13/12/10 as CiA 402:
  // in progress 0/0/0, attained while stopping 0/1/0, done 0/1/1, error 1/0/x (x: stopped),
  // not started or interrupted 0/0/1. Methods 7-14 and 23-30 (home switch cam, with / without
  // index pulse) first search the cam in their initial direction (7-10, 23-26 positive; 11-14,
  // 27-30 negative), reverse once at the limit switch in that direction, then approach the
  // method's edge of the cam as 3-6 do; a cam active at the start is left toward that edge.
  // 0x6098 refuses by SDO (abort 0x06090030, value range exceeded) the methods CiA 402-2 reserves
  // (15, 16, 31, 32, 36, 38-127) and vendor ones (negative), as a real drive refuses a value it
  // does not support. Errors: method 0 (none), no homing speeds, a limit
  // switch reached where the method does not look for it (for 7-14, 23-30: a second one).
  // Once stopped (done or error) the drive holds that position with its position loop (0x2300).
  [[nodiscard]] bool homed() const noexcept { return homing_attained_; }
  HomingFixture homing_fixture;
  // The statusword the drive reports now (0x6041).
  [[nodiscard]] std::uint16_t current_statusword() const noexcept { return statusword(); }

  // Fault injection: drive fault with an EMCY error code (e.g. 0x2310 over-current).
  void inject_fault(std::uint16_t emcy_code) noexcept;

 protected:
  std::uint32_t read_app(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                         std::uint8_t& size) noexcept override;
  std::uint32_t write_app(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                          std::uint8_t size) noexcept override;
  [[nodiscard]] bool tpdo_mappable(const hal::canopen::PdoEntry& e) const noexcept override;
  [[nodiscard]] bool rpdo_mappable(const hal::canopen::PdoEntry& e) const noexcept override;
  [[nodiscard]] std::uint32_t tpdo_value(std::uint16_t index, std::uint8_t sub) const noexcept override;
  void rpdo_value(std::uint16_t index, std::uint8_t sub, std::uint32_t value) noexcept override;
  void on_sync_app(bool new_rpdo) noexcept override;
  void on_reset_app() noexcept override;
  void on_rpdo_timeout() noexcept override;
  void on_heartbeat_lost() noexcept override;

 private:
  void fault(std::uint16_t code, std::uint8_t reg) noexcept;
  void update_torque() noexcept;
  void on_controlword(std::uint16_t cw) noexcept;
  [[nodiscard]] std::uint16_t statusword() const noexcept;
  [[nodiscard]] std::int32_t position_counts() const noexcept;

  hal::cia402::JointScaling scaling_;
  hal::cia402::DeviceStateMachine sm_;
  JointSample sample_{};
  std::int8_t mode_ = 0;
  std::uint16_t controlword_ = 0;
  std::int16_t target_permille_ = 0;
  std::uint16_t pending_cw_ = 0;
  std::int16_t pending_target_ = 0;
  std::int32_t target_position_ = 0, pending_position_ = 0;  // CSP, counts
  std::int32_t target_velocity_ = 0, pending_velocity_ = 0;  // CSV, counts/s
  std::int16_t torque_offset_ = 0, pending_offset_ = 0;       // 0x60B2 (CSP/CSV feed-forward), per mille
  // CSP velocity feed-forward: the target's rate of change between the last two targets latched.
  double target_velocity_ff_rad_s_ = 0.0;
  std::int64_t target_position_ns_ = -1;  // SYNC time the current target position was latched
  std::uint16_t max_permille_ = 1000;
  double applied_nm_ = 0.0;
  bool was_fault_ = false;
  // 0x6007 on a lost master heartbeat: 0 none, 1 fault, 2 disable voltage, 3 quick stop
  // (negative, manufacturer-specific values are refused).
  std::int16_t abort_option_ = 1;
  bool abort_quick_stop_ = false;  // option 3 in progress: Switch On Disabled at the next SYNC
  std::uint32_t supported_modes_ = 0;  // 0x6502 of the EDS
  std::int64_t home_shift_ = 0;        // counts subtracted from the encoder after homing
  bool homing_attained_ = false;
  bool homing_error_ = false;
  // Homing with motion: phases of one search, see homed().
  enum class HomingPhase : std::uint8_t { kIdle, kSeek, kSearch, kBack, kFinal, kIndex, kStop };
  void start_homing(std::int8_t method) noexcept;
  void homing_step() noexcept;
  void homing_done(std::int64_t home_raw) noexcept;
  void homing_fail() noexcept;
  [[nodiscard]] std::int64_t raw_counts() const noexcept;
  [[nodiscard]] bool switch_active(std::int64_t raw) const noexcept;
  HomingPhase homing_phase_ = HomingPhase::kIdle;
  bool homing_stopped_ = true;     // statusword bit 10 in mode 6
  int homing_dir_ = 0;             // current search direction in counts (+1, -1)
  int homing_final_dir_ = 0;       // direction of the last approach (and the index search)
  int homing_sense_ = 0;           // +1: the switch is active above its edge, -1: below
  bool homing_side_active_ = false;  // the side of the switch the last approach starts from
  bool homing_index_ = false;      // the home is the index pulse after the edge
  int homing_target_limit_ = 0;    // -1 / +1: the method looks for that limit switch
  int homing_reverse_limit_ = 0;   // -1 / +1: kSeek reverses at that limit switch (7-14, 23-30)
  std::int64_t homing_cam_lo_ = 0, homing_cam_hi_ = -1;  // raw counts of the cam (lo > hi: none)
  std::int64_t homing_edge_ = 0;   // raw count of the switch edge
  std::int64_t homing_prev_raw_ = 0;
  std::int64_t homing_prev_ns_ = -1;
  double homing_v_ref_ = 0.0;      // counts/s, signed
  std::int64_t homing_hold_raw_ = 0;  // raw count held once stopped
  std::uint16_t last_cw_ = 0;
};

// IMU node: orientation, angular velocity and acceleration TPDOs (docs/can-protocol.md).
class EmulatedImu final : public EmulatedNode {
 public:
  EmulatedImu(hal::CanTransport& bus, std::uint8_t node_id, std::shared_ptr<const hal::eds::DeviceDescription> od = nullptr);
  void set_sample(const ImuSample& s) noexcept { sample_ = s; }
  void inject_fault(std::uint16_t emcy_code) noexcept;

 protected:
  std::uint32_t read_app(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                         std::uint8_t& size) noexcept override;
  std::uint32_t write_app(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                          std::uint8_t size) noexcept override;
  [[nodiscard]] bool tpdo_mappable(const hal::canopen::PdoEntry& e) const noexcept override;
  [[nodiscard]] bool rpdo_mappable(const hal::canopen::PdoEntry&) const noexcept override { return false; }
  [[nodiscard]] std::uint32_t tpdo_value(std::uint16_t index, std::uint8_t sub) const noexcept override;

 private:
  ImuSample sample_{};
};

// Any other node (bus plan role "other": an I/O module, a sensor): no application behaviour, its
// object dictionary is the EDS (every PDO-mappable readable entry can go into its TPDOs, with the
// value it holds); a test sets its process data (inputs) with set_value and raises errors by EMCY.
class EmulatedGenericNode final : public EmulatedNode {
 public:
  EmulatedGenericNode(hal::CanTransport& bus, std::uint8_t node_id, std::shared_ptr<const hal::eds::DeviceDescription> od);
  // The node's own value of an object (e.g. an input it measured): false if the EDS has no such
  // numeric entry.
  bool set_value(std::uint16_t index, std::uint8_t sub, std::uint32_t value) noexcept { return set_parameter(index, sub, value); }
  [[nodiscard]] std::uint32_t value(std::uint16_t index, std::uint8_t sub) const noexcept { return parameter_value(index, sub); }
  // An error (EMCY with the code, error register 0x81) and its end (EMCY 0x0000, register 0).
  void inject_fault(std::uint16_t emcy_code) noexcept;
  void clear_fault() noexcept;

 protected:
  std::uint32_t read_app(std::uint16_t, std::uint8_t, std::uint32_t&, std::uint8_t&) noexcept override;
  std::uint32_t write_app(std::uint16_t, std::uint8_t, std::uint32_t, std::uint8_t) noexcept override;
  [[nodiscard]] bool tpdo_mappable(const hal::canopen::PdoEntry&) const noexcept override { return true; }
  // Outputs: every PDO-mappable writable EDS entry can go into its RPDO (the EDS decides).
  [[nodiscard]] bool rpdo_mappable(const hal::canopen::PdoEntry&) const noexcept override { return true; }
  [[nodiscard]] std::uint32_t tpdo_value(std::uint16_t index, std::uint8_t sub) const noexcept override {
    return parameter_value(index, sub);
  }
  // A received RPDO's values are latched and become the objects' values at the next SYNC
  // (synchronous RPDO, transmission type 1-240) or at once (255, event-driven).
  void rpdo_value(std::uint16_t index, std::uint8_t sub, std::uint32_t value) noexcept override;
  void on_sync_app(bool new_rpdo) noexcept override;
  // RPDO deadline (0x1400:5) expired: EMCY 0x8250 (RPDO timeout), error register 0x11.
  void on_rpdo_timeout() noexcept override;
  void on_reset_app() noexcept override { latched_count_ = 0; }

 private:
  struct Latched {
    std::uint16_t index = 0;
    std::uint8_t sub = 0;
    std::uint32_t value = 0;
  };
  std::array<Latched, hal::canopen::kMaxPdoEntries> latched_{};
  std::size_t latched_count_ = 0;
};

}  // namespace comand::sim
