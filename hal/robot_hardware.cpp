#include "hal/robot_hardware.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <thread>

namespace comand::hal {

namespace co = canopen;
namespace pr = protocol;

const char* to_string(HalEventKind k) noexcept {
  switch (k) {
    case HalEventKind::kTpdoMissed: return "TPDO missed";
    case HalEventKind::kNodeLost: return "node lost";
    case HalEventKind::kNodeRecovered: return "node recovered";
    case HalEventKind::kHeartbeatTimeout: return "heartbeat timeout";
    case HalEventKind::kNmtStateChanged: return "NMT state changed";
    case HalEventKind::kNodeRebooted: return "node rebooted";
    case HalEventKind::kEmcy: return "EMCY";
    case HalEventKind::kDriveFault: return "drive fault";
    case HalEventKind::kDriveDisabled: return "drive disabled";
    case HalEventKind::kBusOff: return "bus-off";
    case HalEventKind::kErrorPassive: return "error passive";
    case HalEventKind::kBusRestarted: return "bus restarted";
    case HalEventKind::kRxOverflow: return "rx overflow";
    case HalEventKind::kTxDropped: return "tx dropped";
    case HalEventKind::kMalformedFrame: return "malformed frame";
    case HalEventKind::kInvalidTorque: return "invalid torque";
    case HalEventKind::kCount: break;
  }
  return "?";
}

RobotHardware::RobotHardware(BusPlan plan, std::vector<CanTransport*> buses, RobotHardwareOptions options)
    : plan_(std::move(plan)), buses_(std::move(buses)), wait_set_(buses_), options_(std::move(options)) {
  if (buses_.size() != plan_.buses.size()) {
    throw std::runtime_error(plan_.source + ": " + std::to_string(plan_.buses.size()) +
                             " buses planned but " + std::to_string(buses_.size()) + " transports given");
  }
  for (std::size_t i = 0; i < buses_.size(); ++i) {
    if (buses_[i] == nullptr) throw std::runtime_error(plan_.source + ": no transport for bus " + plan_.buses[i].name);
    if (plan_.buses[i].fd() && !buses_[i]->fd_enabled()) {
      throw std::runtime_error(plan_.source + ": bus '" + plan_.buses[i].name +
                               "' is planned as CAN FD but its transport is classic-only");
    }
  }
  const double period_ms = 1000.0 / plan_.cycle_rate_hz;
  for (const JointConfig& j : plan_.joints) {
    if (plan_.rpdo_timeout_ms <= 2.0 * j.rate_divider * period_ms) {
      throw std::runtime_error(plan_.source + ": key 'rpdo_timeout_ms' = '" + std::to_string(plan_.rpdo_timeout_ms) +
                               "': expected more than two RPDO periods of joint " + j.name + " (" +
                               std::to_string(2.0 * j.rate_divider * period_ms) + " ms)");
    }
  }
  loads_ = compute_bus_loads(plan_);
  // Checked before the table is logged: a plan above 100 % is an error, never an info line.
  const std::vector<std::string> load_warnings = check_bus_loads(loads_, plan_);  // throws above 100 %
  const std::string table = format_bus_loads(loads_, plan_);
  for (std::size_t p = 0, q; p < table.size(); p = q + 1) {
    q = table.find('\n', p);
    if (q == std::string::npos) q = table.size();
    spdlog::info("{}", table.substr(p, q - p));
  }
  for (const std::string& w : load_warnings) spdlog::warn("{}", w);

  by_id_.assign(buses_.size(), {});
  for (auto& t : by_id_) t.fill(-1);
  nodes_.reserve(plan_.joints.size() + 1 + plan_.nodes.size());
  for (std::size_t j = 0; j < plan_.joints.size(); ++j) {
    const JointConfig& c = plan_.joints[j];
    Node n;
    n.bus = c.bus;
    n.id = c.node;
    n.joint = static_cast<int>(j);
    n.divider = c.rate_divider;
    n.phase = c.phase;
    n.pdos = pr::drive_pdos(plan_.buses[static_cast<std::size_t>(c.bus)].fd(), c.mode, c.torque_feedforward);
    n.mode = c.mode;
    n.torque_offset = c.torque_feedforward && c.mode != cia402::kModeCyclicSyncTorque;
    n.scaling = c.scaling;
    n.max_permille = static_cast<std::int16_t>(std::min(32767.0, c.max_torque_nm / c.scaling.rated_torque_nm * 1000.0));
    n.sdo = co::SdoClient(*buses_[static_cast<std::size_t>(c.bus)], c.node, static_cast<std::int64_t>(c.sdo_timeout_ms) * 1'000'000);
    n.sdo_retries = c.sdo_retries;
    n.eds = c.eds != nullptr ? c.eds : eds::generic_drive();
    nodes_.push_back(n);
  }
  if (plan_.imu.present) {
    Node n;
    n.bus = plan_.imu.bus;
    n.id = plan_.imu.node;
    n.joint = -1;
    n.divider = plan_.imu.rate_divider;
    n.phase = plan_.imu.phase;
    n.pdos = pr::imu_pdos(plan_.buses[static_cast<std::size_t>(n.bus)].fd());
    n.sdo = co::SdoClient(*buses_[static_cast<std::size_t>(n.bus)], n.id, static_cast<std::int64_t>(plan_.imu.sdo_timeout_ms) * 1'000'000);
    n.sdo_retries = plan_.imu.sdo_retries;
    n.eds = plan_.imu.eds != nullptr ? plan_.imu.eds : eds::generic_imu();
    imu_index_ = static_cast<int>(nodes_.size());
    nodes_.push_back(n);
  }
  for (std::size_t k = 0; k < plan_.nodes.size(); ++k) {
    const OtherNodeConfig& c = plan_.nodes[k];
    Node n;
    n.bus = c.bus;
    n.id = c.node;
    n.other = static_cast<int>(k);
    n.divider = c.rate_divider;
    n.phase = c.phase;
    n.pdos = other_node_pdos(c);
    n.sdo = co::SdoClient(*buses_[static_cast<std::size_t>(c.bus)], c.node, static_cast<std::int64_t>(c.sdo_timeout_ms) * 1'000'000);
    n.sdo_retries = c.sdo_retries;
    n.eds = c.eds;
    std::size_t v = 0;
    for (int t = 0; t < n.pdos.tpdo_count; ++t) {
      n.first_value[static_cast<std::size_t>(t)] = static_cast<std::uint8_t>(v);
      v += n.pdos.tpdo[static_cast<std::size_t>(t)].count;
    }
    for (std::size_t e = 0; e < c.values.size() && e < n.value_types.size(); ++e) n.value_types[e] = c.values[e].data_type;
    for (std::size_t e = 0; e < c.outputs.size() && e < n.out_raw.size(); ++e) {
      n.out_value[e] = c.outputs[e].initial;
      n.out_raw[e] = encode_output(c.outputs[e].data_type, c.outputs[e].initial);
    }
    if (c.rpdo_refresh_ms > 0) {
      n.refresh_cycles = static_cast<std::uint64_t>(std::ceil(c.rpdo_refresh_ms / period_ms - 1e-9));
    }
    if (!c.outputs.empty() && plan_.rpdo_timeout_ms <= 2.0 * c.rate_divider * period_ms) {
      throw std::runtime_error(plan_.source + ": key 'rpdo_timeout_ms' = '" + std::to_string(plan_.rpdo_timeout_ms) +
                               "': expected more than two RPDO periods of node " + c.name + " (" +
                               std::to_string(2.0 * c.rate_divider * period_ms) + " ms)");
    }
    nodes_.push_back(n);
  }
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    Node& n = nodes_[i];
    for (int t = 0; t < n.pdos.tpdo_count; ++t) n.tpdo_cob[static_cast<std::size_t>(t)] = co::tpdo_cob_id(t + 1, n.id);
    by_id_[static_cast<std::size_t>(n.bus)][n.id] = static_cast<std::int16_t>(i);
  }
  bus_off_.assign(buses_.size(), 0);
  bus_malformed_last_cycle_.assign(buses_.size(), 0);
}

std::int64_t RobotHardware::now() const noexcept {
  if (options_.clock) return options_.clock();
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch()).count();
}

void RobotHardware::wait_step() {
  if (options_.wait_hook) {
    options_.wait_hook();
  } else {
    std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
}

const RobotHardware::Node* RobotHardware::node_of(int ref) const noexcept {
  if (ref == kImuJoint) return imu_index_ >= 0 ? &nodes_[static_cast<std::size_t>(imu_index_)] : nullptr;
  if (const int k = other_node_index(ref); k >= 0) {
    for (const Node& n : nodes_) {
      if (n.other == k) return &n;
    }
    return nullptr;
  }
  if (ref < 0 || static_cast<std::size_t>(ref) >= plan_.joints.size()) return nullptr;
  return &nodes_[static_cast<std::size_t>(ref)];
}

std::string RobotHardware::describe(const Node& n) const {
  const std::string who = n.joint >= 0   ? "joint " + plan_.joints[static_cast<std::size_t>(n.joint)].name
                          : n.other >= 0 ? "node " + plan_.nodes[static_cast<std::size_t>(n.other)].name
                                         : "IMU " + plan_.imu.name;
  return "bus '" + plan_.buses[static_cast<std::size_t>(n.bus)].name + "' (" +
         plan_.buses[static_cast<std::size_t>(n.bus)].interface + ") node " + std::to_string(n.id) + " (" + who + ")";
}

std::string RobotHardware::device_name(int joint) const {
  const Node* n = node_of(joint);
  return n != nullptr ? n->device_name : std::string();
}

co::Emcy RobotHardware::last_emcy(int joint) const noexcept {
  const Node* n = node_of(joint);
  return n != nullptr ? n->last_emcy : co::Emcy{};
}

std::uint64_t RobotHardware::tpdo_misses(int joint) const noexcept {
  const Node* n = node_of(joint);
  return n != nullptr ? n->tpdo_misses : 0;
}

HardwareState RobotHardware::make_state() const {
  HardwareState s;
  const std::size_t n = plan_.joints.size();
  s.position_rad.assign(n, 0.0);
  s.velocity_rad_s.assign(n, 0.0);
  s.torque_nm.assign(n, 0.0);
  s.fresh.assign(n, 0);
  s.valid.assign(n, 0);
  s.current.assign(n, 0);
  s.drive_state.assign(n, cia402::State::kUnknown);
  s.nodes.resize(plan_.nodes.size());
  for (std::size_t k = 0; k < plan_.nodes.size(); ++k) {
    s.nodes[k].count = static_cast<std::uint8_t>(plan_.nodes[k].values.size());
    s.nodes[k].output_count = static_cast<std::uint8_t>(std::min(plan_.nodes[k].outputs.size(), kMaxOtherNodeOutputs));
    for (std::size_t e = 0; e < s.nodes[k].output_count; ++e) s.nodes[k].output[e] = plan_.nodes[k].outputs[e].initial;
  }
  return s;
}

void RobotHardware::emit(HalEventKind k, int bus, const Node* n, std::uint32_t code) noexcept {
  ++event_counts_[static_cast<std::size_t>(k)];
  if (ev_size_ == events_.size()) {
    ++events_dropped_;
    return;
  }
  HalEvent& e = events_[(ev_head_ + ev_size_) % events_.size()];
  e.kind = k;
  e.bus = static_cast<std::int16_t>(bus);
  e.joint = n == nullptr ? std::int16_t{-1} : n->ref();
  e.node = n == nullptr ? 0 : n->id;
  e.code = code;
  e.cycle = cycle_;
  ++ev_size_;
}

bool RobotHardware::poll_event(HalEvent& out) noexcept {
  if (ev_size_ == 0) return false;
  out = events_[ev_head_];
  ev_head_ = (ev_head_ + 1) % events_.size();
  --ev_size_;
  return true;
}

void RobotHardware::malformed(int bus, Node* n, std::uint32_t code) noexcept {
  // Every malformed frame is counted; at most one event per node (or bus) per 1000 cycles.
  const std::uint64_t limit = 1000;
  std::uint64_t& last = n != nullptr ? n->malformed_last_cycle : bus_malformed_last_cycle_[static_cast<std::size_t>(bus)];
  if (last != 0 && cycle_ + 1 - last < limit) {
    ++event_counts_[static_cast<std::size_t>(HalEventKind::kMalformedFrame)];
    return;
  }
  last = cycle_ + 1;
  emit(HalEventKind::kMalformedFrame, bus, n, code);
}

namespace {
// A mapped object's raw bits as a number: signed types sign-extended, REAL32 as the float.
double decode_value(std::uint16_t type, std::uint8_t bits, std::uint32_t v) noexcept {
  switch (type) {
    case eds::type::kInteger8: return static_cast<std::int8_t>(static_cast<std::uint8_t>(v));
    case eds::type::kInteger16: return static_cast<std::int16_t>(static_cast<std::uint16_t>(v));
    case eds::type::kInteger32: return static_cast<std::int32_t>(v);
    case eds::type::kReal32: {
      float x = 0;
      static_assert(sizeof(x) == sizeof(v));
      std::memcpy(&x, &v, sizeof(x));
      return x;
    }
    default: return bits >= 32 ? static_cast<double>(v) : static_cast<double>(v & ((1U << bits) - 1U));
  }
}
}  // namespace

void RobotHardware::handle_tpdo(Node& n, int which, const CanFrame& f) noexcept {
  const co::PdoMapping& m = n.pdos.tpdo[static_cast<std::size_t>(which)];
  const std::uint8_t size = m.byte_size();
  const bool ok_len = f.len == size || (f.is_fd() && f.len == fd_round_up_length(size));
  if (!ok_len) {
    malformed(n.bus, &n, f.id | (static_cast<std::uint32_t>(f.len) << 16));
    return;
  }
  std::size_t off = 0;
  if (n.other >= 0) {
    for (std::uint8_t i = 0; i < m.count; ++i) {
      const co::PdoEntry& e = m.entries[i];
      const std::uint32_t v = co::read_le(f.payload(), off, e.bits / 8U);
      off += e.bits / 8U;
      const std::size_t k = n.first_value[static_cast<std::size_t>(which)] + i;
      if (k < n.values.size()) n.values[k] = decode_value(n.value_types[k], e.bits, v);
    }
    n.received_mask = static_cast<std::uint8_t>(n.received_mask | (1U << which));
    return;
  }
  for (std::uint8_t i = 0; i < m.count; ++i) {
    const co::PdoEntry& e = m.entries[i];
    const std::uint32_t v = co::read_le(f.payload(), off, e.bits / 8U);
    off += e.bits / 8U;
    switch (e.index) {
      case cia402::kStatusword: n.statusword = static_cast<std::uint16_t>(v); break;
      case cia402::kPositionActual:
        n.pos = static_cast<std::int32_t>(v);
        n.pos_seen = true;
        break;
      case cia402::kVelocityActual: n.vel = static_cast<std::int32_t>(v); break;
      case cia402::kTorqueActual: n.tq = static_cast<std::int16_t>(static_cast<std::uint16_t>(v)); break;
      case pr::kImuOrientation:
        if (e.subindex >= 1 && e.subindex <= 4) n.imu_raw[e.subindex - 1U] = static_cast<std::int16_t>(static_cast<std::uint16_t>(v));
        break;
      case pr::kImuAngularVelocity:
        if (e.subindex >= 1 && e.subindex <= 3) n.imu_raw[3U + e.subindex] = static_cast<std::int16_t>(static_cast<std::uint16_t>(v));
        break;
      case pr::kImuAcceleration:
        if (e.subindex >= 1 && e.subindex <= 3) n.imu_raw[6U + e.subindex] = static_cast<std::int16_t>(static_cast<std::uint16_t>(v));
        break;
      default: break;
    }
  }
  n.received_mask = static_cast<std::uint8_t>(n.received_mask | (1U << which));
}

void RobotHardware::handle_frame(int bus, const CanFrame& f) noexcept {
  if (f.is_extended() || (f.flags & CanFrame::kRemote) != 0) {
    malformed(bus, nullptr, f.id);
    return;
  }
  const std::uint32_t fn = f.id & 0x780;
  const std::uint8_t id = static_cast<std::uint8_t>(f.id & 0x7F);
  if (f.id == co::kSyncCobId || f.id == co::kNmtCobId) return;  // another master's frames: not ours
  const std::int16_t idx = by_id_[static_cast<std::size_t>(bus)][id];
  if (idx < 0) {
    malformed(bus, nullptr, f.id);
    return;
  }
  Node& n = nodes_[static_cast<std::size_t>(idx)];
  switch (fn) {
    case 0x080: {
      std::uint8_t node = 0;
      co::Emcy e;
      if (co::parse_emcy(f, node, e) != co::Parse::kOk) {
        malformed(bus, &n, f.id);
        return;
      }
      n.last_emcy = e;
      n.emcy_active = e.error_code != 0;
      if (e.error_code != 0) emit(HalEventKind::kEmcy, bus, &n, e.error_code | (static_cast<std::uint32_t>(e.error_register) << 16));
      return;
    }
    case 0x180:
    case 0x280:
    case 0x380: {
      for (int t = 0; t < n.pdos.tpdo_count; ++t) {
        if (n.tpdo_cob[static_cast<std::size_t>(t)] == f.id) {
          handle_tpdo(n, t, f);
          return;
        }
      }
      malformed(bus, &n, f.id);
      return;
    }
    case 0x580:
      (void)n.sdo.on_frame(f);
      return;
    case 0x700: {
      std::uint8_t node = 0;
      co::NmtState s{};
      if (co::parse_heartbeat(f, node, s) != co::Parse::kOk) {
        malformed(bus, &n, f.id);
        return;
      }
      if (s == co::NmtState::kBootUp) {
        n.booted = true;
        n.emcy_active = false;
        n.rpdo_sent = false;  // a rebooted node lost its outputs: send them at its next slot
        if (active_) emit(HalEventKind::kNodeRebooted, bus, &n, 0);
        n.nmt = co::NmtState::kPreOperational;
        return;
      }
      n.last_heartbeat_ns = now();
      n.heartbeat_timed_out = false;
      if (active_ && s != n.nmt && s != co::NmtState::kOperational) {
        emit(HalEventKind::kNmtStateChanged, bus, &n, static_cast<std::uint32_t>(s));
      }
      n.nmt = s;
      return;
    }
    default:
      malformed(bus, &n, f.id);
      return;
  }
}

void RobotHardware::handle_bus_events() noexcept {
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    CanBusEvent ev;
    while (buses_[b]->poll_event(ev)) {
      const int bus = static_cast<int>(b);
      switch (ev.kind) {
        case CanBusEvent::Kind::kBusOff:
          bus_off_[b] = 1;
          emit(HalEventKind::kBusOff, bus, nullptr, ev.detail);
          break;
        case CanBusEvent::Kind::kRestarted:
          bus_off_[b] = 0;
          emit(HalEventKind::kBusRestarted, bus, nullptr, ev.detail);
          break;
        case CanBusEvent::Kind::kErrorPassive:
          emit(HalEventKind::kErrorPassive, bus, nullptr, ev.detail);
          break;
        case CanBusEvent::Kind::kRxOverflow:
          emit(HalEventKind::kRxOverflow, bus, nullptr, ev.detail);
          break;
        default:
          break;
      }
    }
  }
}

bool RobotHardware::active_in_cycle(const Node& n) const noexcept {
  return (static_cast<int>(sync_counter_) - 1) % n.divider == n.phase;
}

bool RobotHardware::joint_commanded_in_cycle(int joint) const noexcept {
  if (joint < 0 || static_cast<std::size_t>(joint) >= plan_.joints.size()) return false;
  return active_in_cycle(nodes_[static_cast<std::size_t>(joint)]);
}

bool RobotHardware::cycle_complete() const noexcept {
  for (const Node& n : nodes_) {
    if (n.received_mask != n.expected_mask) return false;
  }
  return true;
}

void RobotHardware::receive_all(std::int64_t wait_ns) noexcept {
  // The bound of the I/O wait is real (steady) time even when the control clock is simulated.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::nanoseconds(wait_ns);
  if (wait_set_.usable()) {
    // SocketCAN: one ppoll over every bus per pass, reads only where something arrived (each a
    // recvmmsg batch), instead of a read per bus per pass (docs/hal.md, "One wait over all buses").
    std::chrono::nanoseconds wait(0);
    for (;;) {
      const std::uint64_t ready = wait_set_.wait(wait);
      for (std::size_t b = 0; b < buses_.size(); ++b) {
        if ((ready & (std::uint64_t{1} << b)) == 0) continue;
        CanFrame f;
        while (buses_[b]->receive(f, std::chrono::nanoseconds(0)) == CanStatus::kOk) handle_frame(static_cast<int>(b), f);
      }
      if (active_ && cycle_complete()) return;
      wait = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - std::chrono::steady_clock::now());
      if (wait.count() <= 0) return;
    }
  }
  for (;;) {
    bool any = false;
    for (std::size_t b = 0; b < buses_.size(); ++b) {
      CanFrame f;
      while (buses_[b]->receive(f, std::chrono::nanoseconds(0)) == CanStatus::kOk) {
        handle_frame(static_cast<int>(b), f);
        any = true;
      }
    }
    if (active_ && cycle_complete()) return;
    const auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return;
    if (!any) {
      // Bounded wait on the first bus still missing data.
      std::size_t wait_bus = 0;
      for (const Node& n : nodes_) {
        if (n.received_mask != n.expected_mask) {
          wait_bus = static_cast<std::size_t>(n.bus);
          break;
        }
      }
      CanFrame f;
      const auto slice = std::min(left, std::chrono::nanoseconds(200'000));
      if (buses_[wait_bus]->receive(f, slice) == CanStatus::kOk) handle_frame(static_cast<int>(wait_bus), f);
    }
  }
}

// ---------------------------------------------------------------- cycle

CycleStatus RobotHardware::sync() noexcept {
  if (!active_) return CycleStatus::kNotActive;
  // TPDOs carry no SYNC counter: frames of the previous cycle that arrived after its read must be
  // consumed now, or the coming read() would take them as this cycle's samples.
  receive_all(0);
  ++cycle_;
  sync_counter_ = static_cast<std::uint8_t>(sync_counter_ % pr::kSyncCounterOverflow + 1);
  for (Node& n : nodes_) {
    n.received_mask = 0;
    n.expected_mask = active_in_cycle(n) ? static_cast<std::uint8_t>((1U << n.pdos.tpdo_count) - 1U) : 0;
  }
  // The master's heartbeat (the drives consume it, docs/can-protocol.md), before the SYNC.
  if (plan_.master_heartbeat_ms > 0 && master_heartbeat_on_) {
    const std::int64_t t = now();
    if (t >= next_master_heartbeat_ns_) {
      const CanFrame hb = co::make_heartbeat(pr::kMasterNodeId, co::NmtState::kOperational);
      for (std::size_t b = 0; b < buses_.size(); ++b) {
        if (buses_[b]->send(hb) == CanStatus::kWouldBlock) emit(HalEventKind::kTxDropped, static_cast<int>(b), nullptr, hb.id);
      }
      const std::int64_t period = static_cast<std::int64_t>(plan_.master_heartbeat_ms) * 1'000'000;
      next_master_heartbeat_ns_ = next_master_heartbeat_ns_ + period > t ? next_master_heartbeat_ns_ + period : t + period;
    }
  }
  const CanFrame f = co::make_sync(sync_counter_);
  CycleStatus st = CycleStatus::kOk;
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    const CanStatus s = buses_[b]->send(f);
    if (s == CanStatus::kWouldBlock) emit(HalEventKind::kTxDropped, static_cast<int>(b), nullptr, f.id);
    if (s != CanStatus::kOk) st = CycleStatus::kIncomplete;
  }
  return st;
}

CycleStatus RobotHardware::read(HardwareState& out) noexcept {
  if (!active_) return CycleStatus::kNotActive;
  receive_all(options_.read_timeout_ns);
  handle_bus_events();
  const std::int64_t t = now();
  const std::int64_t hb_timeout = static_cast<std::int64_t>(plan_.heartbeat_timeout_ms) * 1'000'000;
  bool missing = false;
  bool fault = false;
  for (Node& n : nodes_) {
    const bool fresh = n.expected_mask != 0 && n.received_mask == n.expected_mask;
    if (n.expected_mask != 0) {
      if (!fresh) {
        missing = true;
        ++n.tpdo_misses;
        emit(HalEventKind::kTpdoMissed, n.bus, &n, static_cast<std::uint32_t>(n.expected_mask & ~n.received_mask));
        if (++n.misses == plan_.tpdo_miss_limit) {
          n.lost = true;
          emit(HalEventKind::kNodeLost, n.bus, &n, static_cast<std::uint32_t>(n.misses));
        }
      } else {
        n.misses = 0;
        if (n.lost) {
          n.lost = false;
          emit(HalEventKind::kNodeRecovered, n.bus, &n, 0);
        }
      }
    }
    if (!n.heartbeat_timed_out && t - n.last_heartbeat_ns > hb_timeout) {
      n.heartbeat_timed_out = true;
      emit(HalEventKind::kHeartbeatTimeout, n.bus, &n, static_cast<std::uint32_t>((t - n.last_heartbeat_ns) / 1'000'000));
    }
    if (n.joint >= 0) {
      const auto j = static_cast<std::size_t>(n.joint);
      if (fresh) {
        const cia402::State s = cia402::decode_statusword(n.statusword);
        const bool was_fault = n.state == cia402::State::kFault || n.state == cia402::State::kFaultReactionActive;
        const bool is_fault = s == cia402::State::kFault || s == cia402::State::kFaultReactionActive;
        if (is_fault && !was_fault) emit(HalEventKind::kDriveFault, n.bus, &n, n.statusword);
        if (!is_fault && n.state == cia402::State::kOperationEnabled && s != cia402::State::kOperationEnabled &&
            n.seq.goal() == cia402::DriveSequencer::Goal::kOperationEnabled) {
          emit(HalEventKind::kDriveDisabled, n.bus, &n, n.statusword);
        }
        n.state = s;
        out.position_rad[j] = n.scaling.position_rad(n.pos);
        out.velocity_rad_s[j] = n.scaling.velocity_rad_s(n.vel);
        out.torque_nm[j] = n.scaling.torque_nm(n.tq);
      }
      out.fresh[j] = fresh ? 1 : 0;
      out.valid[j] = (!n.lost && n.state != cia402::State::kUnknown) ? 1 : 0;
      // Behind a bus off nothing is current, also a divided node between its slots (no miss yet).
      out.current[j] = (out.valid[j] != 0 && n.misses == 0 && bus_off_[static_cast<std::size_t>(n.bus)] == 0) ? 1 : 0;
      out.drive_state[j] = n.state;
      if (n.state == cia402::State::kFault || n.state == cia402::State::kFaultReactionActive) fault = true;
    } else if (n.other >= 0) {
      OtherNodeData& d = out.nodes[static_cast<std::size_t>(n.other)];
      if (fresh) {
        for (std::size_t k = 0; k < d.count && k < n.values.size(); ++k) d.value[k] = n.values[k];
        n.data_seen = true;
      }
      for (std::size_t k = 0; k < d.output_count && k < n.out_value.size(); ++k) d.output[k] = n.out_value[k];
      d.fresh = fresh;
      d.valid = !n.lost && !n.heartbeat_timed_out && (n.data_seen || n.pdos.tpdo_count == 0);
      d.error = n.emcy_active;
      if (n.emcy_active) fault = true;
    } else {
      if (fresh) {
        for (int k = 0; k < 4; ++k) out.imu_orientation_wxyz[static_cast<std::size_t>(k)] = n.imu_raw[static_cast<std::size_t>(k)] * pr::kImuQuaternionScale;
        for (int k = 0; k < 3; ++k) {
          out.imu_angular_velocity_rad_s[static_cast<std::size_t>(k)] = n.imu_raw[static_cast<std::size_t>(4 + k)] * pr::kImuGyroScale_rad_s;
          out.imu_acceleration_m_s2[static_cast<std::size_t>(k)] = n.imu_raw[static_cast<std::size_t>(7 + k)] * pr::kImuAccelScale_m_s2;
          const std::int16_t raw = n.imu_raw[static_cast<std::size_t>(7 + k)];
          out.imu_acceleration_saturated[static_cast<std::size_t>(k)] =
              raw == std::numeric_limits<std::int16_t>::max() || raw == std::numeric_limits<std::int16_t>::min();
        }
        n.state = cia402::State::kOperationEnabled;  // the IMU has no CiA 402 state: marks "data seen"
      }
      out.imu_fresh = fresh;
      // An IMU that reported an error keeps sending, but its data must not be used.
      out.imu_valid = !n.lost && n.state != cia402::State::kUnknown && !n.emcy_active;
      if (n.emcy_active) fault = true;
    }
    if (n.lost || n.heartbeat_timed_out) fault = true;
  }
  for (std::uint8_t b : bus_off_) fault = fault || b != 0;
  out.cycle = cycle_;
  if (fault) return CycleStatus::kFault;
  return missing ? CycleStatus::kIncomplete : CycleStatus::kOk;
}

CycleStatus RobotHardware::write(std::span<const double> torque_nm, std::span<const double> position_rad,
                                 std::span<const double> velocity_rad_s) noexcept {
  if (!active_) return CycleStatus::kNotActive;
  CycleStatus st = CycleStatus::kOk;
  // RPDO1 of a node: id and length (CAN FD: rounded up to a valid FD length) for its bus.
  auto rpdo_frame = [this](const Node& n) noexcept {
    CanFrame f;
    f.id = co::rpdo_cob_id(1, n.id);
    const std::uint8_t size = n.pdos.rpdo.byte_size();
    const bool fd = plan_.buses[static_cast<std::size_t>(n.bus)].fd();
    f.len = fd ? fd_round_up_length(size) : size;
    if (fd) f.flags = CanFrame::kFd | CanFrame::kBrs;
    return f;
  };
  auto send_rpdo = [this, &st](Node& n, const CanFrame& f) noexcept {
    const CanStatus s = buses_[static_cast<std::size_t>(n.bus)]->send(f);
    if (s == CanStatus::kWouldBlock) emit(HalEventKind::kTxDropped, n.bus, &n, f.id);
    if (s != CanStatus::kOk) st = CycleStatus::kIncomplete;
    return s == CanStatus::kOk;
  };
  for (Node& n : nodes_) {
    if (n.other >= 0 && n.pdos.rpdo_count > 0 && active_in_cycle(n)) {
      // An other node's outputs: its RPDO1 with the values set (set_output) or the initial ones;
      // every slot cycle, or (send on change) when they changed or the refresh period is over.
      const co::PdoMapping& m = n.pdos.rpdo;
      const std::size_t outs = std::min<std::size_t>(m.count, n.out_raw.size());
      if (n.refresh_cycles > 0 && n.rpdo_sent && cycle_ - n.last_rpdo_cycle < n.refresh_cycles &&
          std::equal(n.out_raw.begin(), n.out_raw.begin() + static_cast<std::ptrdiff_t>(outs), n.sent_raw.begin())) {
        continue;
      }
      CanFrame f = rpdo_frame(n);
      std::size_t off = 0;
      for (std::size_t e = 0; e < outs; ++e) {
        co::write_le(f.data, off, m.entries[e].bits / 8U, n.out_raw[e]);
        off += m.entries[e].bits / 8U;
      }
      if (send_rpdo(n, f)) {  // a frame not sent goes out at the next slot
        n.sent_raw = n.out_raw;
        n.last_rpdo_cycle = cycle_;
        n.rpdo_sent = true;
      }
      continue;
    }
    if (n.joint < 0 || !active_in_cycle(n)) continue;
    const auto j = static_cast<std::size_t>(n.joint);
    const std::uint16_t cw = n.seq.next(n.state);
    const bool enabled = n.state == cia402::State::kOperationEnabled;
    std::int16_t tq = 0;
    std::int32_t target_vel = 0;
    // CST: the target torque; CSP/CSV with the torque offset 0x60B2 mapped: the feed-forward.
    if (n.mode != cia402::kModeCyclicSyncTorque && n.torque_offset) {
      if (j < torque_nm.size() && !std::isfinite(torque_nm[j])) {
        emit(HalEventKind::kInvalidTorque, n.bus, &n, 0);
      } else if (enabled && j < torque_nm.size()) {
        tq = std::clamp(n.scaling.torque_permille(torque_nm[j]), static_cast<std::int16_t>(-n.max_permille), n.max_permille);
      }
    }
    if (n.mode == cia402::kModeCyclicSyncTorque) {
      if (j < torque_nm.size() && !std::isfinite(torque_nm[j])) {
        emit(HalEventKind::kInvalidTorque, n.bus, &n, 0);
      } else if (enabled && j < torque_nm.size()) {
        tq = std::clamp(n.scaling.torque_permille(torque_nm[j]), static_cast<std::int16_t>(-n.max_permille), n.max_permille);
      }
    } else if (n.mode == cia402::kModeCyclicSyncPosition) {
      if (!enabled) {
        if (n.pos_seen) n.target_pos = n.pos;  // follow the actual position until enabled
      } else if (j < position_rad.size()) {
        if (std::isfinite(position_rad[j])) {
          n.target_pos = n.scaling.position_counts(position_rad[j]);
        } else {
          emit(HalEventKind::kInvalidTorque, n.bus, &n, 1);
        }
      }
    } else if (j < velocity_rad_s.size()) {
      if (!std::isfinite(velocity_rad_s[j])) {
        emit(HalEventKind::kInvalidTorque, n.bus, &n, 2);
      } else if (enabled) {
        target_vel = n.scaling.velocity_counts_per_s(velocity_rad_s[j]);
      }
    }
    CanFrame f = rpdo_frame(n);
    const co::PdoMapping& m = n.pdos.rpdo;
    std::size_t off = 0;
    for (std::uint8_t e = 0; e < m.count; ++e) {
      std::uint32_t v = 0;
      switch (m.entries[e].index) {
        case cia402::kControlword: v = cw; break;
        case cia402::kTargetTorque:
        case cia402::kTorqueOffset: v = static_cast<std::uint16_t>(tq); break;
        case cia402::kTargetPosition: v = static_cast<std::uint32_t>(n.target_pos); break;
        case cia402::kTargetVelocity: v = static_cast<std::uint32_t>(target_vel); break;
        default: break;
      }
      co::write_le(f.data, off, m.entries[e].bits / 8U, v);
      off += m.entries[e].bits / 8U;
    }
    (void)send_rpdo(n, f);
  }
  return st;
}

HalFaultStatus RobotHardware::fault_status() const noexcept {
  HalFaultStatus f;
  auto mark = [&f](bool& flag, const Node& n) {
    if (!f.any()) f.joint = n.ref();
    flag = true;
  };
  if (!active_) return f;
  for (const Node& n : nodes_) {
    if (n.joint >= 0 && (n.state == cia402::State::kFault || n.state == cia402::State::kFaultReactionActive)) {
      mark(f.drive_fault, n);
    }
    if (n.lost) mark(f.node_lost, n);
    if (n.heartbeat_timed_out) mark(f.heartbeat_timeout, n);
    if (n.is_imu() && n.emcy_active) mark(f.imu_fault, n);
    if (n.other >= 0 && n.emcy_active) mark(f.node_fault, n);
  }
  for (std::uint8_t b : bus_off_) {
    if (b != 0) {
      if (!f.any()) f.joint = -1;
      f.bus_off = true;
    }
  }
  return f;
}

bool RobotHardware::set_output(int node, int output, std::uint32_t raw, double value) noexcept {
  if (node < 0 || static_cast<std::size_t>(node) >= plan_.nodes.size()) return false;
  if (output < 0 || static_cast<std::size_t>(output) >= plan_.nodes[static_cast<std::size_t>(node)].outputs.size() ||
      static_cast<std::size_t>(output) >= kMaxOtherNodeOutputs) {
    return false;
  }
  for (Node& n : nodes_) {
    if (n.other != node) continue;
    n.out_raw[static_cast<std::size_t>(output)] = raw;
    n.out_value[static_cast<std::size_t>(output)] = value;
    return true;
  }
  return false;
}

void RobotHardware::request_fault_reset() noexcept {
  for (Node& n : nodes_) {
    if (n.joint >= 0) n.seq.request_fault_reset();
  }
}

void RobotHardware::quick_stop() noexcept {
  for (Node& n : nodes_) n.seq.set_goal(cia402::DriveSequencer::Goal::kQuickStop);
}

void RobotHardware::enable() noexcept {
  for (Node& n : nodes_) n.seq.set_goal(cia402::DriveSequencer::Goal::kOperationEnabled);
}

}  // namespace comand::hal
