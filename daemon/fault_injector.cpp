#include "daemon/fault_injector.hpp"

#include "hal/canopen.hpp"
#include "hal/cia402.hpp"

namespace comand::daemon {

namespace co = hal::canopen;

const char* to_string(InjectedFault f) noexcept {
  switch (f) {
    case InjectedFault::kDriveFault: return "drive_fault";
    case InjectedFault::kSilentNode: return "silence";
    case InjectedFault::kBusOff: return "bus_off";
    case InjectedFault::kImuFault: return "imu_fault";
    case InjectedFault::kImuBadData: return "imu_bad_data";
  }
  return "?";
}

namespace {

// The node a frame comes from (CiA 301 predefined connection set), 0 for NMT/SYNC/master frames.
std::uint8_t sender(const hal::CanFrame& f) noexcept {
  if (f.is_extended()) return 0;
  const std::uint32_t fn = f.id & 0x780U;
  const auto node = static_cast<std::uint8_t>(f.id & 0x7FU);
  if (node == 0) return 0;  // NMT, SYNC
  switch (fn) {
    case 0x080: case 0x180: case 0x280: case 0x380: case 0x480: case 0x580: case 0x700:
      return node;
    default:
      return 0;
  }
}

constexpr std::uint16_t kEmcyGeneric = 0x1000;
constexpr std::uint16_t kEmcyDeviceHardware = 0x5000;

}  // namespace

void FaultInjectingTransport::queue_emcy(std::uint8_t node, std::uint16_t code, std::uint8_t reg) noexcept {
  if (synth_size_ == synth_.size()) return;  // bounded; the level (statusword, silence) still holds
  co::Emcy e;
  e.error_code = code;
  e.error_register = reg;
  synth_[(synth_head_ + synth_size_) % synth_.size()] = co::make_emcy(node, e);
  ++synth_size_;
}

void FaultInjectingTransport::set(InjectedFault fault, std::uint8_t node, bool on, std::uint16_t code) noexcept {
  if (fault != InjectedFault::kBusOff && (node == 0 || node >= 128)) return;
  switch (fault) {
    case InjectedFault::kDriveFault:
      if (on && drive_fault_[node] == 0) queue_emcy(node, kEmcyGeneric, 0x01);
      if (!on && drive_fault_[node] != 0) queue_emcy(node, 0x0000, 0x00);
      drive_fault_[node] = on ? 1 : 0;
      break;
    case InjectedFault::kSilentNode:
      silent_[node] = on ? 1 : 0;
      break;
    case InjectedFault::kBusOff:
      if (on != bus_off_) {
        hal::CanBusEvent e;
        e.kind = on ? hal::CanBusEvent::Kind::kBusOff : hal::CanBusEvent::Kind::kRestarted;
        (void)events_.push(e);
      }
      bus_off_ = on;
      break;
    case InjectedFault::kImuFault:
      if (on) queue_emcy(node, code != 0 ? code : kEmcyDeviceHardware, 0x81);
      if (!on && imu_fault_[node] != 0) queue_emcy(node, 0x0000, 0x00);
      imu_fault_[node] = on ? 1 : 0;
      break;
    case InjectedFault::kImuBadData:
      bad_data_[node] = on ? 1 : 0;
      break;
  }
}

void FaultInjectingTransport::clear_all() noexcept {
  for (std::size_t n = 1; n < 128; ++n) {
    const auto node = static_cast<std::uint8_t>(n);
    set(InjectedFault::kDriveFault, node, false);
    set(InjectedFault::kSilentNode, node, false);
    set(InjectedFault::kImuFault, node, false);
    set(InjectedFault::kImuBadData, node, false);
  }
  set(InjectedFault::kBusOff, 0, false);
}

int FaultInjectingTransport::active() const noexcept {
  int n = bus_off_ ? 1 : 0;
  for (std::size_t k = 0; k < 128; ++k) n += drive_fault_[k] + silent_[k] + imu_fault_[k] + bad_data_[k];
  return n;
}

hal::CanStatus FaultInjectingTransport::send(const hal::CanFrame& frame) noexcept {
  if (bus_off_) return hal::CanStatus::kBusOff;
  // The master's fault-reset edge ends an injected drive fault, as it would end a real one.
  const std::uint32_t node = frame.id - 0x200U;
  if (!frame.is_extended() && node >= 1 && node < 128 && drive_fault_[node] != 0 && frame.len >= 2) {
    const auto cw = static_cast<std::uint16_t>(frame.data[0] | (frame.data[1] << 8U));
    if ((cw & hal::cia402::kCwFaultReset) != 0) {
      drive_fault_[node] = 0;
      queue_emcy(static_cast<std::uint8_t>(node), 0x0000, 0x00);  // error reset
    }
  }
  return inner_.send(frame);
}

hal::CanStatus FaultInjectingTransport::receive(hal::CanFrame& out, std::chrono::nanoseconds timeout) noexcept {
  if (synth_size_ > 0) {
    out = synth_[synth_head_];
    synth_head_ = (synth_head_ + 1) % synth_.size();
    --synth_size_;
    return hal::CanStatus::kOk;
  }
  for (;;) {
    const hal::CanStatus s = inner_.receive(out, timeout);
    if (s != hal::CanStatus::kOk) return s;
    timeout = std::chrono::nanoseconds(0);  // a dropped frame: look only at what is there already
    if (bus_off_) continue;
    const std::uint8_t node = sender(out);
    if (node != 0 && silent_[node] != 0) continue;
    if (node != 0 && drive_fault_[node] != 0 && out.id == co::tpdo_cob_id(1, node) && out.len >= 2) {
      // TPDO1 starts with the statusword in every mapping of the comand profile (hal/protocol.hpp).
      constexpr std::uint16_t kStateBits = 0x006F;
      const auto sw = static_cast<std::uint16_t>(out.data[0] | (out.data[1] << 8U));
      const std::uint16_t fault = hal::cia402::encode_statusword(hal::cia402::State::kFault);
      const auto faulted = static_cast<std::uint16_t>((sw & ~kStateBits) | (fault & kStateBits));
      out.data[0] = static_cast<std::uint8_t>(faulted & 0xFFU);
      out.data[1] = static_cast<std::uint8_t>(faulted >> 8U);
    }
    if (node != 0 && bad_data_[node] != 0 && out.id == co::tpdo_cob_id(1, node)) {
      // The IMU's TPDO1 starts with the orientation quaternion (4 x int16) in both layouts.
      for (std::size_t k = 0; k < 8 && k < out.len; ++k) out.data[k] = 0;
    }
    return hal::CanStatus::kOk;
  }
}

bool FaultInjectingTransport::poll_event(hal::CanBusEvent& out) noexcept {
  if (events_.pop(out)) return true;
  return inner_.poll_event(out);
}

}  // namespace comand::daemon
