#pragma once
// One wait over many CAN transports: a single ppoll(2) over the sockets of every bus instead of a
// sweep of non-blocking reads plus a wait on one of them (16 reads per pass on the classic plan).
// docs/hal.md, "One wait over all buses"; its effect on the HIL VM's cycle: "The classic walk in CI".

#include <poll.h>

#include <array>
#include <chrono>
#include <cstdint>
#include <span>

#include "hal/can_transport.hpp"

namespace comand::hal {

class CanWaitSet {
 public:
  static constexpr std::size_t kMaxBuses = 64;

  CanWaitSet() = default;
  // Configuration time. usable() is true when there are 1..kMaxBuses transports and every one has
  // a wait_handle() (SocketCAN, also behind a LoggingTransport); otherwise the caller keeps its
  // per-transport path (the in-process bus has no descriptor).
  explicit CanWaitSet(std::span<CanTransport* const> buses) noexcept;

  [[nodiscard]] bool usable() const noexcept { return usable_; }
  [[nodiscard]] std::size_t size() const noexcept { return count_; }

  // Waits at most `timeout` (0 = only look) until some bus has a frame (or an error frame) to
  // read; bit b of the result is set for each such bus, including those with frames already in
  // the transport's buffer (then without waiting). 0 when the wait elapsed. One system call.
  // Real-time safe (no allocation).
  [[nodiscard]] std::uint64_t wait(std::chrono::nanoseconds timeout) noexcept;

 private:
  std::array<pollfd, kMaxBuses> fds_{};
  std::array<CanTransport*, kMaxBuses> buses_{};
  std::size_t count_ = 0;
  bool usable_ = false;
};

}  // namespace comand::hal
