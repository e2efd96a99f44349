#include "sim/drives/emulated_node.hpp"

#include <algorithm>
#include <cmath>

#include "hal/protocol.hpp"

namespace comand::sim {

using hal::CanFrame;
namespace co = hal::canopen;
namespace ab = hal::canopen::sdo_abort;
namespace pr = hal::protocol;

EmulatedNode::EmulatedNode(hal::CanTransport& bus, std::uint8_t node_id, std::uint32_t device_type)
    : bus_(bus), id_(node_id), device_type_(device_type) {
  reset_communication();
}

bool EmulatedNode::send(const CanFrame& f) noexcept {
  if (faults.silent || !powered_) return false;
  return bus_.send(f) == hal::CanStatus::kOk;
}

void EmulatedNode::send_emcy(std::uint16_t code, std::uint8_t reg) noexcept {
  co::Emcy e;
  e.error_code = code;
  e.error_register = reg;
  if (send(co::make_emcy(id_, e))) ++counters_.emcys_sent;
}

void EmulatedNode::reset_communication() noexcept {
  heartbeat_ms_ = 0;
  sync_overflow_ = 0;
  for (int i = 0; i < kMaxTpdos; ++i) {
    // Every PDO starts invalid: the master must configure and enable it (docs/can-protocol.md).
    tpdo_comm_[static_cast<std::size_t>(i)] = {co::kPdoInvalid | co::tpdo_cob_id(i + 1, id_), 1, 0, 0};
    tpdo_map_[static_cast<std::size_t>(i)] = {};
    tpdo_sync_count_[static_cast<std::size_t>(i)] = 0;
  }
  rpdo_comm_ = {co::kPdoInvalid | co::rpdo_cob_id(1, id_), 1, 0, 0};
  rpdo_map_ = {};
  rpdo_pending_ = false;
  rpdo_monitoring_ = false;
  consumer_ = 0;
  consumer_seen_ = false;
}

void EmulatedNode::power_on(std::int64_t now_ns) noexcept {
  powered_ = true;
  on_reset_app();
  reset_communication();
  error_register_ = 0;
  nmt_ = co::NmtState::kPreOperational;
  next_heartbeat_ns_ = now_ns;
  ++counters_.boots;
  (void)send(co::make_heartbeat(id_, co::NmtState::kBootUp));
}

void EmulatedNode::on_frame(const CanFrame& f, std::int64_t now_ns) noexcept {
  if (faults.silent || !powered_) return;
  if (f.id == co::kNmtCobId) {
    co::NmtCommand cmd{};
    std::uint8_t target = 0;
    if (co::parse_nmt(f, cmd, target) != co::Parse::kOk) return;
    if (target != 0 && target != id_) return;
    switch (cmd) {
      case co::NmtCommand::kStart: nmt_ = co::NmtState::kOperational; break;
      case co::NmtCommand::kStop: nmt_ = co::NmtState::kStopped; break;
      case co::NmtCommand::kEnterPreOperational: nmt_ = co::NmtState::kPreOperational; break;
      case co::NmtCommand::kResetNode:
      case co::NmtCommand::kResetCommunication:
        if (cmd == co::NmtCommand::kResetNode) on_reset_app();
        reset_communication();
        nmt_ = co::NmtState::kPreOperational;
        ++counters_.boots;
        next_heartbeat_ns_ = now_ns;
        (void)send(co::make_heartbeat(id_, co::NmtState::kBootUp));
        break;
    }
    return;
  }
  if (f.id == co::sdo_rx_cob_id(id_)) {
    if (nmt_ != co::NmtState::kStopped) handle_sdo(f);
    return;
  }
  if (consumer_ != 0 && f.id == 0x700U + ((consumer_ >> 16) & 0x7FU) && f.len >= 1) {
    consumer_seen_ = true;
    consumer_last_ns_ = now_ns;
    return;
  }
  if ((rpdo_comm_.cob_id & co::kPdoInvalid) == 0 && f.id == (rpdo_comm_.cob_id & 0x7FF)) {
    handle_rpdo(f, now_ns);
  }
}

void EmulatedNode::handle_rpdo(const CanFrame& f, std::int64_t now_ns) noexcept {
  if (!operational()) return;
  const std::uint8_t size = rpdo_map_.byte_size();
  if (size == 0) return;
  if (f.len < size) {
    ++counters_.rpdo_length_errors;
    send_emcy(0x8210, static_cast<std::uint8_t>(error_register_ | 0x10));  // not processed: too short
    return;
  }
  const bool padded_fd = f.is_fd() && f.len == hal::fd_round_up_length(size);
  if (f.len > size && !padded_fd) {
    ++counters_.rpdo_length_errors;
    send_emcy(0x8220, static_cast<std::uint8_t>(error_register_ | 0x10));  // too long: processed
  }
  std::size_t off = 0;
  for (std::uint8_t i = 0; i < rpdo_map_.count; ++i) {
    const co::PdoEntry& e = rpdo_map_.entries[i];
    rpdo_value(e.index, e.subindex, co::read_le(f.payload(), off, e.bits / 8U));
    off += e.bits / 8U;
  }
  ++counters_.rpdos_received;
  rpdo_pending_ = true;
  rpdo_monitoring_ = true;  // CiA 301: deadline monitoring starts with the first RPDO
  last_rpdo_ns_ = now_ns;
}

void EmulatedNode::on_sync(std::uint8_t counter, std::int64_t /*now_ns*/) noexcept {
  if (faults.silent || !powered_) return;
  ++counters_.syncs;
  on_sync_app(rpdo_pending_);
  rpdo_pending_ = false;
  if (!operational()) return;
  for (int i = 0; i < kMaxTpdos; ++i) {
    const co::PdoComm& c = tpdo_comm_[static_cast<std::size_t>(i)];
    if ((c.cob_id & co::kPdoInvalid) != 0 || tpdo_map_[static_cast<std::size_t>(i)].count == 0) continue;
    const std::uint32_t n = std::max<std::uint32_t>(c.transmission_type, 1);
    bool due = false;
    if (counter != 0 && sync_overflow_ >= 2 && c.sync_start != 0) {
      due = (static_cast<std::uint32_t>(counter) + 240U - c.sync_start) % n == 0;
    } else {
      due = tpdo_sync_count_[static_cast<std::size_t>(i)] % n == 0;
      ++tpdo_sync_count_[static_cast<std::size_t>(i)];
    }
    if (due) send_tpdo(i);
  }
}

void EmulatedNode::send_tpdo(int i) noexcept {
  if (faults.drop_tpdos > 0) {
    --faults.drop_tpdos;
    return;
  }
  const co::PdoMapping& m = tpdo_map_[static_cast<std::size_t>(i)];
  CanFrame f;
  f.id = tpdo_comm_[static_cast<std::size_t>(i)].cob_id & 0x7FF;
  const std::uint8_t size = m.byte_size();
  const bool fd = bus_.fd_enabled();
  f.len = fd ? hal::fd_round_up_length(size) : size;
  if (fd) f.flags = CanFrame::kFd | CanFrame::kBrs;
  std::size_t off = 0;
  for (std::uint8_t k = 0; k < m.count; ++k) {
    co::write_le(f.data, off, m.entries[k].bits / 8U, tpdo_value(m.entries[k].index, m.entries[k].subindex));
    off += m.entries[k].bits / 8U;
  }
  if (faults.malformed_tpdos > 0) {
    --faults.malformed_tpdos;
    f.len = fd ? (size > 8 ? 8 : static_cast<std::uint8_t>(size - 1)) : static_cast<std::uint8_t>(size - 1);
  }
  if (send(f)) ++counters_.tpdos_sent;
}

void EmulatedNode::poll(std::int64_t now_ns) noexcept {
  if (!powered_) return;
  // A silenced node is cut off the bus but alive: its own timers (RPDO deadline) keep running.
  if (heartbeat_ms_ > 0 && !faults.heartbeat_stopped && !faults.silent && now_ns >= next_heartbeat_ns_) {
    if (send(co::make_heartbeat(id_, nmt_))) ++counters_.heartbeats_sent;
    const std::int64_t period = static_cast<std::int64_t>(heartbeat_ms_) * 1'000'000;
    next_heartbeat_ns_ += period;
    if (next_heartbeat_ns_ <= now_ns) next_heartbeat_ns_ = now_ns + period;
  }
  const std::uint32_t consumer_ms = consumer_ & 0xFFFFU;
  if (consumer_seen_ && consumer_ms > 0 && operational() &&
      now_ns - consumer_last_ns_ > static_cast<std::int64_t>(consumer_ms) * 1'000'000) {
    consumer_seen_ = false;  // re-armed by the next heartbeat
    ++counters_.heartbeats_lost;
    on_heartbeat_lost();
  }
  if (rpdo_monitoring_ && rpdo_comm_.event_timer_ms > 0 && operational() &&
      now_ns - last_rpdo_ns_ > static_cast<std::int64_t>(rpdo_comm_.event_timer_ms) * 1'000'000) {
    rpdo_monitoring_ = false;  // re-armed by the next RPDO
    on_rpdo_timeout();
  }
}

void EmulatedNode::handle_sdo(const CanFrame& f) noexcept {
  co::SdoMessage m;
  const co::Parse p = co::parse_sdo(f, id_, true, m);
  ++counters_.sdo_requests;
  auto reply_abort = [&](std::uint32_t code) {
    ++counters_.sdo_aborts;
    (void)send(co::make_sdo(id_, {co::SdoMessage::Kind::kAbort, m.index, m.subindex, 0, code}));
  };
  if (p != co::Parse::kOk) {
    if (f.len == 8) reply_abort(ab::kBadCommand);
    return;
  }
  if (m.kind == co::SdoMessage::Kind::kAbort) return;  // client gave up: nothing in progress
  if (m.kind == co::SdoMessage::Kind::kUploadRequest) {
    std::uint32_t value = 0;
    std::uint8_t size = 0;
    const std::uint32_t code = read_object(m.index, m.subindex, value, size);
    if (code != 0) {
      reply_abort(code);
      return;
    }
    (void)send(co::make_sdo(id_, {co::SdoMessage::Kind::kUploadResponse, m.index, m.subindex, size, value}));
    return;
  }
  // Download: check the size against the object first.
  std::uint32_t old = 0;
  std::uint8_t size = 0;
  std::uint32_t code = read_object(m.index, m.subindex, old, size);
  if (code == ab::kWriteOnly) code = 0;
  if (code == 0 && m.size != 0 && m.size != size) code = ab::kLengthMismatch;
  if (code == 0) code = write_object(m.index, m.subindex, m.value, size);
  if (code != 0) {
    reply_abort(code);
    return;
  }
  (void)send(co::make_sdo(id_, {co::SdoMessage::Kind::kDownloadAck, m.index, m.subindex, 0, 0}));
}

std::uint32_t EmulatedNode::read_object(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                                        std::uint8_t& size) noexcept {
  auto one = [&](std::uint32_t v, std::uint8_t s) -> std::uint32_t {
    if (sub != 0) return ab::kNoSubindex;
    value = v;
    size = s;
    return 0;
  };
  if (index == pr::kDeviceType) return one(device_type_, 4);
  if (index == pr::kErrorRegister) return one(error_register_, 1);
  if (index == pr::kProducerHeartbeat) return one(heartbeat_ms_, 2);
  if (index == pr::kSyncOverflow) return one(sync_overflow_, 1);
  if (index == pr::kConsumerHeartbeat) {
    if (sub == 0) {
      value = 1;
      size = 1;
      return 0;
    }
    if (sub != 1) return ab::kNoSubindex;
    value = consumer_;
    size = 4;
    return 0;
  }
  if (index == pr::kRpdoComm || index == pr::kTpdoComm || index == pr::kTpdoComm + 1 ||
      index == pr::kTpdoComm + 2) {
    const bool tpdo = index != pr::kRpdoComm;
    const co::PdoComm& c = tpdo ? tpdo_comm_[index - pr::kTpdoComm] : rpdo_comm_;
    switch (sub) {
      case 0: value = tpdo ? 6 : 5; size = 1; return 0;
      case pr::kCommCobId: value = c.cob_id; size = 4; return 0;
      case pr::kCommTransmissionType: value = c.transmission_type; size = 1; return 0;
      case pr::kCommEventTimer: value = c.event_timer_ms; size = 2; return 0;
      case pr::kCommSyncStart:
        if (!tpdo) return ab::kNoSubindex;
        value = c.sync_start;
        size = 1;
        return 0;
      default: return ab::kNoSubindex;
    }
  }
  if (index == pr::kRpdoMap || (index >= pr::kTpdoMap && index < pr::kTpdoMap + kMaxTpdos)) {
    const co::PdoMapping& m = index == pr::kRpdoMap ? rpdo_map_ : tpdo_map_[index - pr::kTpdoMap];
    if (sub == 0) {
      value = m.count;
      size = 1;
      return 0;
    }
    if (sub > co::kMaxPdoEntries) return ab::kNoSubindex;
    value = m.entries[sub - 1U].encode();
    size = 4;
    return 0;
  }
  return read_app(index, sub, value, size);
}

std::uint32_t EmulatedNode::write_mapping(co::PdoMapping& m, const co::PdoComm& c, bool tpdo,
                                          std::uint8_t sub, std::uint32_t value) noexcept {
  if ((c.cob_id & co::kPdoInvalid) == 0) return ab::kDeviceState;  // disable the PDO first
  const std::uint8_t max_bytes = bus_.fd_enabled() ? 64 : 8;
  if (sub == 0) {
    if (value > co::kMaxPdoEntries) return ab::kValueRange;
    unsigned bits = 0;
    for (std::uint32_t i = 0; i < value; ++i) {
      const co::PdoEntry& e = m.entries[i];
      if (e.bits == 0 || !(tpdo ? tpdo_mappable(e) : rpdo_mappable(e))) return ab::kCannotMap;
      bits += e.bits;
    }
    if (bits > 8U * max_bytes) return ab::kPdoTooLong;
    m.count = static_cast<std::uint8_t>(value);
    return 0;
  }
  if (m.count != 0) return ab::kUnsupportedAccess;  // CiA 301: set sub 0 to 0 before changing entries
  if (sub > co::kMaxPdoEntries) return ab::kNoSubindex;
  const co::PdoEntry e = co::PdoEntry::decode(value);
  if (!(tpdo ? tpdo_mappable(e) : rpdo_mappable(e))) return ab::kCannotMap;
  m.entries[sub - 1U] = e;
  return 0;
}

std::uint32_t EmulatedNode::write_object(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                                         std::uint8_t /*size*/) noexcept {
  if (index == pr::kDeviceType || index == pr::kErrorRegister) return ab::kReadOnly;
  if (index == pr::kProducerHeartbeat) {
    heartbeat_ms_ = static_cast<std::uint16_t>(value);
    return 0;
  }
  if (index == pr::kConsumerHeartbeat) {
    if (sub == 0) return ab::kReadOnly;
    if (sub != 1) return ab::kNoSubindex;
    consumer_ = value & 0x007FFFFFU;
    consumer_seen_ = false;
    return 0;
  }
  if (index == pr::kSyncOverflow) {
    if (value == 1 || value > 240) return ab::kValueRange;
    sync_overflow_ = static_cast<std::uint8_t>(value);
    return 0;
  }
  if (index == pr::kRpdoComm || (index >= pr::kTpdoComm && index < pr::kTpdoComm + kMaxTpdos)) {
    const bool tpdo = index != pr::kRpdoComm;
    co::PdoComm& c = tpdo ? tpdo_comm_[index - pr::kTpdoComm] : rpdo_comm_;
    switch (sub) {
      case 0: return ab::kReadOnly;
      case pr::kCommCobId: {
        const bool was_valid = (c.cob_id & co::kPdoInvalid) == 0;
        const bool valid = (value & co::kPdoInvalid) == 0;
        if ((value & 0x1FFFF800U & ~co::kPdoInvalid) != 0) return ab::kValueRange;  // 11-bit only
        if (was_valid && valid && (value & 0x7FF) != (c.cob_id & 0x7FF)) return ab::kValueRange;
        c.cob_id = value;
        if (tpdo && valid) tpdo_sync_count_[index - pr::kTpdoComm] = 0;
        return 0;
      }
      case pr::kCommTransmissionType:
        if (value == 0 || value > 240) return ab::kValueRange;  // synchronous cyclic only
        c.transmission_type = static_cast<std::uint8_t>(value);
        return 0;
      case pr::kCommEventTimer:
        c.event_timer_ms = static_cast<std::uint16_t>(value);
        return 0;
      case pr::kCommSyncStart:
        if (!tpdo) return ab::kNoSubindex;
        if (value > 240) return ab::kValueRange;
        c.sync_start = static_cast<std::uint8_t>(value);
        return 0;
      default: return ab::kNoSubindex;
    }
  }
  if (index == pr::kRpdoMap) return write_mapping(rpdo_map_, rpdo_comm_, false, sub, value);
  if (index >= pr::kTpdoMap && index < pr::kTpdoMap + kMaxTpdos) {
    return write_mapping(tpdo_map_[index - pr::kTpdoMap], tpdo_comm_[index - pr::kTpdoMap], true, sub, value);
  }
  return write_app(index, sub, value, 0);
}

// ---------------------------------------------------------------- drive
namespace cia = hal::cia402;

EmulatedDrive::EmulatedDrive(hal::CanTransport& bus, std::uint8_t node_id,
                             const cia::JointScaling& scaling)
    : EmulatedNode(bus, node_id, cia::kDeviceTypeServo), scaling_(scaling) {}

void EmulatedDrive::on_reset_app() noexcept {
  sm_.reset();
  sm_.step();  // self-test done at boot: Not Ready To Switch On -> Switch On Disabled (T1)
  mode_ = 0;
  controlword_ = pending_cw_ = 0;
  target_permille_ = pending_target_ = 0;
  max_permille_ = 1000;
  abort_option_ = 1;
  abort_quick_stop_ = false;
  applied_nm_ = 0.0;
  was_fault_ = false;
  error_register_ = 0;
}

void EmulatedDrive::fault(std::uint16_t code, std::uint8_t reg) noexcept {
  sm_.raise_fault();
  error_register_ = static_cast<std::uint8_t>(reg | 0x01);
  applied_nm_ = 0.0;
  send_emcy(code, error_register_);
}

void EmulatedDrive::inject_fault(std::uint16_t emcy_code) noexcept {
  const std::uint8_t reg = (emcy_code & 0xF000) == 0x2000 ? 0x02 : (emcy_code & 0xF000) == 0x4000 ? 0x08 : 0x20;
  fault(emcy_code, reg);
}

void EmulatedDrive::on_rpdo_timeout() noexcept { fault(pr::kEmcyRpdoTimeout, 0x10); }

void EmulatedDrive::on_heartbeat_lost() noexcept {
  // CiA 402 abort connection option code (0x6007): what a lost master heartbeat does.
  switch (abort_option_) {
    case 1:  // fault signal
      fault(pr::kEmcyHeartbeat, 0x10);
      break;
    case 2:  // disable voltage command: Switch On Disabled, torque off at once
      (void)sm_.on_controlword(cia::kCwDisableVoltage);
      applied_nm_ = 0.0;
      send_emcy(pr::kEmcyHeartbeat, static_cast<std::uint8_t>(error_register_ | 0x11));
      break;
    case 3:  // quick stop command, then Switch On Disabled (quick stop option code 2, see below)
      (void)sm_.on_controlword(cia::kCwQuickStop);
      abort_quick_stop_ = sm_.state() == cia::State::kQuickStopActive;
      applied_nm_ = 0.0;
      send_emcy(pr::kEmcyHeartbeat, static_cast<std::uint8_t>(error_register_ | 0x11));
      break;
    default:  // 0: no action (the heartbeat event is counted)
      break;
  }
}

void EmulatedDrive::update_torque() noexcept {
  if (!sm_.torque_enabled() || mode_ != cia::kModeCyclicSyncTorque) {
    applied_nm_ = 0.0;
    return;
  }
  const int lim = max_permille_;
  const int t = std::clamp<int>(target_permille_, -lim, lim);
  applied_nm_ = scaling_.torque_nm(static_cast<std::int16_t>(t));
}

void EmulatedDrive::on_sync_app(bool new_rpdo) noexcept {
  if (abort_quick_stop_) {
    // Quick stop option code 2 (0x605A, not configurable here): stop, then Switch On Disabled
    // (T12). In cyclic synchronous torque mode the stop is immediate (torque off), so T12 follows
    // at the next SYNC, before any RPDO: a stuck master's "enable operation" cannot resume (T16).
    abort_quick_stop_ = false;
    if (sm_.state() == cia::State::kQuickStopActive) (void)sm_.on_controlword(cia::kCwDisableVoltage);
  }
  if (new_rpdo) {
    controlword_ = pending_cw_;
    target_permille_ = pending_target_;
    (void)sm_.on_controlword(controlword_);
  }
  sm_.step();
  const bool is_fault = sm_.state() == cia::State::kFault;
  if (was_fault_ && !is_fault) {
    error_register_ = 0;
    send_emcy(0x0000, 0);  // error reset
  }
  was_fault_ = is_fault || sm_.state() == cia::State::kFaultReactionActive;
  update_torque();
}

void EmulatedDrive::rpdo_value(std::uint16_t index, std::uint8_t sub, std::uint32_t value) noexcept {
  if (sub != 0) return;
  if (index == cia::kControlword) pending_cw_ = static_cast<std::uint16_t>(value);
  if (index == cia::kTargetTorque) pending_target_ = static_cast<std::int16_t>(static_cast<std::uint16_t>(value));
}

bool EmulatedDrive::tpdo_mappable(const co::PdoEntry& e) const noexcept {
  if (e.subindex != 0) return false;
  switch (e.index) {
    case cia::kStatusword: return e.bits == 16;
    case cia::kPositionActual: return e.bits == 32;
    case cia::kVelocityActual: return e.bits == 32;
    case cia::kTorqueActual: return e.bits == 16;
    case cia::kModesOfOperationDisplay: return e.bits == 8;
    default: return false;
  }
}

bool EmulatedDrive::rpdo_mappable(const co::PdoEntry& e) const noexcept {
  if (e.subindex != 0) return false;
  return (e.index == cia::kControlword && e.bits == 16) || (e.index == cia::kTargetTorque && e.bits == 16);
}

std::uint32_t EmulatedDrive::tpdo_value(std::uint16_t index, std::uint8_t /*sub*/) const noexcept {
  switch (index) {
    case cia::kStatusword: return sm_.statusword();
    case cia::kPositionActual: return static_cast<std::uint32_t>(scaling_.position_counts(sample_.position_rad));
    case cia::kVelocityActual:
      return static_cast<std::uint32_t>(scaling_.velocity_counts_per_s(sample_.velocity_rad_s));
    case cia::kTorqueActual:
      return static_cast<std::uint16_t>(scaling_.torque_permille(sample_.torque_nm));
    case cia::kModesOfOperationDisplay: return static_cast<std::uint8_t>(mode_);
    default: return 0;
  }
}

std::uint32_t EmulatedDrive::read_app(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                                      std::uint8_t& size) noexcept {
  if (sub != 0) {
    switch (index) {
      case cia::kControlword: case cia::kStatusword: case cia::kModesOfOperation:
      case cia::kModesOfOperationDisplay: case cia::kPositionActual: case cia::kVelocityActual:
      case cia::kTargetTorque: case cia::kMaxTorque: case cia::kMotorRatedTorque: case cia::kTorqueActual:
        return ab::kNoSubindex;
      default: return ab::kNoObject;
    }
  }
  switch (index) {
    case cia::kControlword: value = controlword_; size = 2; return 0;
    case cia::kStatusword: value = sm_.statusword(); size = 2; return 0;
    case cia::kModesOfOperation:
    case cia::kModesOfOperationDisplay: value = static_cast<std::uint8_t>(mode_); size = 1; return 0;
    case cia::kPositionActual:
    case cia::kVelocityActual:
    case cia::kTorqueActual:
      value = tpdo_value(index, 0);
      size = index == cia::kTorqueActual ? 2 : 4;
      return 0;
    case cia::kTargetTorque: value = static_cast<std::uint16_t>(target_permille_); size = 2; return 0;
    case cia::kMaxTorque: value = max_permille_; size = 2; return 0;
    case cia::kMotorRatedTorque:
      value = static_cast<std::uint32_t>(std::lround(scaling_.rated_torque_nm * 1000.0));
      size = 4;
      return 0;
    case pr::kAbortConnectionOption:
      value = static_cast<std::uint16_t>(abort_option_);
      size = 2;
      return 0;
    default: return ab::kNoObject;
  }
}

std::uint32_t EmulatedDrive::write_app(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                                       std::uint8_t /*size*/) noexcept {
  if (sub != 0) return ab::kNoSubindex;
  switch (index) {
    case cia::kControlword:
      controlword_ = static_cast<std::uint16_t>(value);
      (void)sm_.on_controlword(controlword_);
      return 0;
    case cia::kModesOfOperation:
      if (static_cast<std::int8_t>(value) != cia::kModeCyclicSyncTorque) return ab::kValueRange;
      mode_ = static_cast<std::int8_t>(value);
      return 0;
    case cia::kTargetTorque:
      target_permille_ = static_cast<std::int16_t>(static_cast<std::uint16_t>(value));
      return 0;
    case cia::kMaxTorque:
      if (value > 32767) return ab::kValueRange;
      max_permille_ = static_cast<std::uint16_t>(value);
      return 0;
    case pr::kAbortConnectionOption: {
      const auto v = static_cast<std::int16_t>(static_cast<std::uint16_t>(value));
      // 0 none, 1 fault, 2 disable voltage, 3 quick stop; negative (manufacturer specific) and
      // other values are not implemented.
      if (v < 0 || v > 3) return ab::kValueRange;
      abort_option_ = v;
      return 0;
    }
    case cia::kStatusword: case cia::kModesOfOperationDisplay: case cia::kPositionActual:
    case cia::kVelocityActual: case cia::kMotorRatedTorque: case cia::kTorqueActual:
      return ab::kReadOnly;
    default: return ab::kNoObject;
  }
}

// ---------------------------------------------------------------- IMU
EmulatedImu::EmulatedImu(hal::CanTransport& bus, std::uint8_t node_id)
    : EmulatedNode(bus, node_id, pr::kDeviceTypeImu) {}

void EmulatedImu::inject_fault(std::uint16_t emcy_code) noexcept {
  error_register_ = 0x81;
  send_emcy(emcy_code, error_register_);
}

bool EmulatedImu::tpdo_mappable(const co::PdoEntry& e) const noexcept {
  if (e.bits != 16) return false;
  if (e.index == pr::kImuOrientation) return e.subindex >= 1 && e.subindex <= 4;
  if (e.index == pr::kImuAngularVelocity || e.index == pr::kImuAcceleration) return e.subindex >= 1 && e.subindex <= 3;
  return false;
}

namespace {
std::uint32_t scaled16(double v, double scale) noexcept {
  const double r = std::nearbyint(v / scale);
  const double c = std::clamp(r, -32768.0, 32767.0);
  return static_cast<std::uint16_t>(static_cast<std::int16_t>(c));
}
}  // namespace

std::uint32_t EmulatedImu::tpdo_value(std::uint16_t index, std::uint8_t sub) const noexcept {
  if (sub == 0) return 0;
  if (index == pr::kImuOrientation && sub <= 4) return scaled16(sample_.orientation_wxyz[sub - 1U], pr::kImuQuaternionScale);
  if (index == pr::kImuAngularVelocity && sub <= 3) return scaled16(sample_.angular_velocity_rad_s[sub - 1U], pr::kImuGyroScale_rad_s);
  if (index == pr::kImuAcceleration && sub <= 3) return scaled16(sample_.acceleration_m_s2[sub - 1U], pr::kImuAccelScale_m_s2);
  return 0;
}

std::uint32_t EmulatedImu::read_app(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                                    std::uint8_t& size) noexcept {
  const bool q = index == pr::kImuOrientation;
  if (!q && index != pr::kImuAngularVelocity && index != pr::kImuAcceleration) return ab::kNoObject;
  const std::uint8_t n = q ? 4 : 3;
  if (sub == 0) {
    value = n;
    size = 1;
    return 0;
  }
  if (sub > n) return ab::kNoSubindex;
  value = tpdo_value(index, sub);
  size = 2;
  return 0;
}

std::uint32_t EmulatedImu::write_app(std::uint16_t index, std::uint8_t /*sub*/, std::uint32_t /*value*/,
                                     std::uint8_t /*size*/) noexcept {
  if (index == pr::kImuOrientation || index == pr::kImuAngularVelocity || index == pr::kImuAcceleration) {
    return ab::kReadOnly;
  }
  return ab::kNoObject;
}

}  // namespace comand::sim
