#pragma once
// SocketCAN raw-socket transport: one non-blocking socket per interface, classic CAN and CAN FD,
// per-ID filters, error frames decoded into bus events, SO_RXQ_OVFL drop counter, kernel receive
// timestamps, a small send buffer so a full TX queue returns EAGAIN instead of queueing stale
// commands (like can-utils and lely-core).

#include <memory>
#include <string>
#include <vector>

#include "hal/can_transport.hpp"

namespace comand::hal {

struct SocketCanOptions {
  std::string interface;           // "can0", "vcan0"
  bool fd = false;                 // enable CAN_RAW_FD_FRAMES
  int send_buffer_bytes = 0;       // SO_SNDBUF; 0 = the kernel minimum (a few frames)
  int receive_buffer_bytes = 0;    // SO_RCVBUF; 0 = kernel default
  bool receive_own_messages = false;
};

class SocketCanTransport final : public CanTransport {
 public:
  // Opens and binds the socket. Throws std::runtime_error naming the interface and the failing
  // call (configuration time only).
  explicit SocketCanTransport(const SocketCanOptions& options);
  ~SocketCanTransport() override;

  [[nodiscard]] CanStatus send(const CanFrame& frame) noexcept override;
  [[nodiscard]] CanStatus receive(CanFrame& out, std::chrono::nanoseconds timeout) noexcept override;
  [[nodiscard]] CanStatus set_filters(std::span<const CanFilter> filters) noexcept override;
  [[nodiscard]] bool poll_event(CanBusEvent& out) noexcept override { return events_.pop(out); }
  [[nodiscard]] BusState bus_state() const noexcept override { return state_; }
  [[nodiscard]] const CanCounters& counters() const noexcept override { return counters_; }
  [[nodiscard]] bool fd_enabled() const noexcept override { return options_.fd; }
  [[nodiscard]] int wait_handle() const noexcept override { return fd_; }
  [[nodiscard]] bool has_buffered() const noexcept override { return next_ < count_; }

  [[nodiscard]] int native_handle() const noexcept { return fd_; }
  [[nodiscard]] const std::string& interface_name() const noexcept { return options_.interface; }

  // True if this process can create AF_CAN raw sockets (the kernel has CAN support loaded).
  [[nodiscard]] static bool kernel_supports_can() noexcept;

 private:
  void handle_error_frame(std::uint32_t can_id, const std::uint8_t* data, std::int64_t ts) noexcept;
  void push_event(CanBusEvent::Kind k, std::uint32_t detail, std::int64_t ts) noexcept;
  // One recvmmsg(2) for up to kBatch queued frames; false if none (errno in `err`).
  bool fill(int& err) noexcept;
  // Decodes slot i of the batch: true for a data frame (written to out), false when it was an
  // error frame or of unexpected size (consumed).
  bool take(std::size_t i, CanFrame& out) noexcept;

  SocketCanOptions options_;
  int fd_ = -1;
  std::uint32_t last_ovfl_ = 0;
  bool have_ovfl_ = false;
  CanCounters counters_;
  CanEventRing<64> events_;
  BusState state_ = BusState::kErrorActive;

  // Receive batch: frames taken from the kernel by one recvmmsg and not yet returned.
  static constexpr std::size_t kBatch = 32;
  static constexpr std::size_t kControlBytes = 64;  // SO_TIMESTAMPNS + SO_RXQ_OVFL cmsgs
  struct Slot;
  std::unique_ptr<Slot[]> slots_;  // kBatch entries, allocated by the constructor
  std::size_t lens_[kBatch]{};
  std::size_t controllens_[kBatch]{};
  std::size_t next_ = 0, count_ = 0;
};

// Pure decoding of an error frame (CAN_ERR_FLAG set) into events; exposed for unit tests and the
// fuzz target. Returns the number of events written to out (at most out.size()).
std::size_t decode_error_frame(std::uint32_t can_id, std::span<const std::uint8_t, 8> data,
                               std::span<CanBusEvent> out) noexcept;

}  // namespace comand::hal
