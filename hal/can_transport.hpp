#pragma once
// CAN transport interface: one bus, non-blocking, bounded waits. Implemented by SocketCanTransport
// (hal/socketcan.hpp) and InprocEndpoint (hal/inproc_bus.hpp) with the same semantics.

#include <chrono>
#include <cstdint>
#include <span>

#include "hal/can_frame.hpp"

namespace comand::hal {

enum class CanStatus : std::uint8_t {
  kOk,
  kWouldBlock,    // send: TX queue full, frame dropped (never queued stale); receive: nothing yet
  kTimeout,       // receive: the bounded wait elapsed without a frame
  kInvalidFrame,  // send: malformed frame, or FD frame on a classic-only transport
  kBusOff,        // send: controller is bus-off, frame dropped
  kIoError,       // unexpected OS error (errno kept in the counters)
  kClosed,        // transport not open
};

[[nodiscard]] const char* to_string(CanStatus s) noexcept;

// Accept a frame when (frame.id & mask) == (id & mask) and the extended flag matches.
struct CanFilter {
  std::uint32_t id = 0;
  std::uint32_t mask = 0x7FF;
  bool extended = false;
};

// Controller state as reported by error frames (or injected on the in-process bus).
enum class BusState : std::uint8_t { kErrorActive, kErrorWarning, kErrorPassive, kBusOff };

// Bus-level events decoded from error frames (SocketCAN) or injected (in-process bus).
struct CanBusEvent {
  enum class Kind : std::uint8_t {
    kErrorWarning,
    kErrorPassive,
    kBusOff,
    kRestarted,        // controller restarted after bus-off
    kBackToActive,     // recovered to error active
    kRxOverflow,       // frames lost in the receive path (SO_RXQ_OVFL or controller overflow)
    kProtocolError,    // bit/form/stuff/CRC/ACK error reported by the controller
    kTxTimeout,
  };
  Kind kind = Kind::kProtocolError;
  std::uint32_t detail = 0;  // error-class bits / dropped-frame delta
  std::int64_t timestamp_ns = 0;
};

[[nodiscard]] const char* to_string(CanBusEvent::Kind k) noexcept;

// Monotonic counters; never reset while the transport lives.
struct CanCounters {
  std::uint64_t tx_frames = 0;
  std::uint64_t tx_dropped = 0;   // TX queue full (EAGAIN / ENOBUFS)
  std::uint64_t tx_errors = 0;    // invalid frame, bus-off, other errors
  std::uint64_t rx_frames = 0;
  std::uint64_t rx_dropped = 0;   // frames the kernel (or in-process queue) had to drop
  std::uint64_t rx_filtered = 0;  // frames the in-process bus did not deliver (filters)
  std::uint64_t rx_errors = 0;    // reads of unexpected size (never seen with raw sockets)
  std::uint64_t error_frames = 0;
  std::uint64_t bus_off = 0;
  std::uint64_t error_passive = 0;
  std::uint64_t restarted = 0;
  std::uint64_t events_dropped = 0;  // bus events lost because the event ring was full
  int last_errno = 0;
};

class CanTransport {
 public:
  virtual ~CanTransport() = default;
  CanTransport() = default;
  CanTransport(const CanTransport&) = delete;
  CanTransport& operator=(const CanTransport&) = delete;

  // Queue one frame for transmission without blocking. A full TX queue returns kWouldBlock and
  // drops the frame (the caller sends fresh data next cycle). Real-time safe.
  [[nodiscard]] virtual CanStatus send(const CanFrame& frame) noexcept = 0;

  // Receive one data frame, waiting at most `timeout` (0 = poll). Error frames are consumed
  // internally and turned into bus events and counters. Real-time safe.
  [[nodiscard]] virtual CanStatus receive(CanFrame& out, std::chrono::nanoseconds timeout) noexcept = 0;

  // Replace the receive filters (configuration time; an empty list accepts nothing).
  [[nodiscard]] virtual CanStatus set_filters(std::span<const CanFilter> filters) noexcept = 0;

  // Next pending bus event, false if none. Real-time safe.
  [[nodiscard]] virtual bool poll_event(CanBusEvent& out) noexcept = 0;

  [[nodiscard]] virtual BusState bus_state() const noexcept = 0;
  [[nodiscard]] virtual const CanCounters& counters() const noexcept = 0;
  [[nodiscard]] virtual bool fd_enabled() const noexcept = 0;

  // A file descriptor that polls readable (POLLIN) while a frame may be waiting, or -1 when the
  // transport has none (in-process bus). Used by CanWaitSet to wait on many buses in one call.
  [[nodiscard]] virtual int wait_handle() const noexcept { return -1; }
  // True while frames already taken from the kernel wait in the transport's own buffer (they do
  // not make wait_handle() readable). Real-time safe.
  [[nodiscard]] virtual bool has_buffered() const noexcept { return false; }
};

// Fixed-capacity ring of bus events (overwrites nothing; counts what it could not keep).
template <std::size_t N>
class CanEventRing {
 public:
  bool push(const CanBusEvent& e) noexcept {
    if (size_ == N) return false;
    buf_[(head_ + size_) % N] = e;
    ++size_;
    return true;
  }
  bool pop(CanBusEvent& out) noexcept {
    if (size_ == 0) return false;
    out = buf_[head_];
    head_ = (head_ + 1) % N;
    --size_;
    return true;
  }
  [[nodiscard]] std::size_t size() const noexcept { return size_; }

 private:
  CanBusEvent buf_[N]{};
  std::size_t head_ = 0;
  std::size_t size_ = 0;
};

// True if `frame` passes at least one filter (SocketCAN CAN_RAW_FILTER semantics).
[[nodiscard]] bool matches_any(std::span<const CanFilter> filters, const CanFrame& frame) noexcept;

}  // namespace comand::hal
