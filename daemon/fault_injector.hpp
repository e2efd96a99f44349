#pragma once
// Fault injection on the wire, for HIL drills and tests (docs/safety.md "Fault injection"): a CAN
// transport between the HAL and one bus that makes the bus look to the master exactly as a real
// fault would: a drive reporting Fault, a node that fell silent, a controller gone bus-off, an IMU
// reporting an error. The HAL, the supervisor and everything downstream run unchanged on what
// they receive; the nodes themselves (emulated or real) are not touched, only the master's view
// of them (and they receive what the HAL sends in reaction, e.g. a fault-reset edge).
//
// The runtime builds these only when the daemon configuration says testing.fault_injection: true
// (off by default, never on a robot); otherwise the HAL talks to the buses directly.
//
// Thread contract: one thread calls everything (the RT thread, or the caller in lockstep); the
// runtime hands requests over through a ring. Real-time safe: no allocation, no lock.

#include <array>
#include <cstdint>

#include "hal/can_transport.hpp"

namespace comand::daemon {

enum class InjectedFault : std::uint8_t {
  // The node's statusword (TPDO1) reads Fault and it sends EMCY 0x1000 (generic error), until the
  // master sends it a fault-reset edge (controlword bit 7) or the injection is cleared.
  kDriveFault,
  // No frame of the node reaches the master (TPDOs, heartbeat, EMCY, SDO replies).
  kSilentNode,
  // The bus reports bus-off: nothing is sent or received. Cleared: a "restarted" bus event.
  kBusOff,
  // The node (the IMU) sends an EMCY with the given error code; cleared: EMCY 0x0000.
  kImuFault,
  // The node's (the IMU's) orientation reads as the zero quaternion in every TPDO1, without any
  // EMCY: a sensor that sends garbage without knowing it (the estimator must refuse it).
  kImuBadData,
};

[[nodiscard]] const char* to_string(InjectedFault f) noexcept;

class FaultInjectingTransport final : public hal::CanTransport {
 public:
  explicit FaultInjectingTransport(hal::CanTransport& inner) noexcept : inner_(inner) {}

  // Starts (on) or ends (off) an injected fault. node: 1..127 (ignored for kBusOff); code: the
  // EMCY error code of kImuFault (0 means 0x5000, device hardware).
  void set(InjectedFault fault, std::uint8_t node, bool on, std::uint16_t code = 0) noexcept;
  // Ends every injected fault of this bus.
  void clear_all() noexcept;
  // Number of injected faults active now (a drive fault ends by itself at the fault-reset edge).
  [[nodiscard]] int active() const noexcept;
  [[nodiscard]] bool drive_fault(std::uint8_t node) const noexcept { return node < 128 && drive_fault_[node] != 0; }
  [[nodiscard]] bool silent(std::uint8_t node) const noexcept { return node < 128 && silent_[node] != 0; }
  [[nodiscard]] bool bus_off() const noexcept { return bus_off_; }

  [[nodiscard]] hal::CanStatus send(const hal::CanFrame& frame) noexcept override;
  [[nodiscard]] hal::CanStatus receive(hal::CanFrame& out, std::chrono::nanoseconds timeout) noexcept override;
  [[nodiscard]] hal::CanStatus set_filters(std::span<const hal::CanFilter> filters) noexcept override {
    return inner_.set_filters(filters);
  }
  [[nodiscard]] bool poll_event(hal::CanBusEvent& out) noexcept override;
  [[nodiscard]] hal::BusState bus_state() const noexcept override {
    return bus_off_ ? hal::BusState::kBusOff : inner_.bus_state();
  }
  [[nodiscard]] const hal::CanCounters& counters() const noexcept override { return inner_.counters(); }
  [[nodiscard]] bool fd_enabled() const noexcept override { return inner_.fd_enabled(); }
  // The synthesised EMCYs count as buffered frames, so hal::CanWaitSet sees them.
  [[nodiscard]] int wait_handle() const noexcept override { return inner_.wait_handle(); }
  [[nodiscard]] bool has_buffered() const noexcept override { return synth_size_ > 0 || inner_.has_buffered(); }

 private:
  void queue_emcy(std::uint8_t node, std::uint16_t code, std::uint8_t reg) noexcept;

  hal::CanTransport& inner_;
  std::array<std::uint8_t, 128> drive_fault_{};
  std::array<std::uint8_t, 128> silent_{};
  std::array<std::uint8_t, 128> imu_fault_{};
  std::array<std::uint8_t, 128> bad_data_{};
  bool bus_off_ = false;
  // Frames the injected faults make the nodes "send" (EMCY), delivered before the bus's own.
  std::array<hal::CanFrame, 32> synth_{};
  std::size_t synth_head_ = 0, synth_size_ = 0;
  hal::CanEventRing<8> events_;
};

}  // namespace comand::daemon
