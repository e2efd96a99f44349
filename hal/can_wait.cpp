#include "hal/can_wait.hpp"

#include <ctime>

namespace comand::hal {

CanWaitSet::CanWaitSet(std::span<CanTransport* const> buses) noexcept {
  if (buses.empty() || buses.size() > kMaxBuses) return;
  for (std::size_t b = 0; b < buses.size(); ++b) {
    const int fd = buses[b] != nullptr ? buses[b]->wait_handle() : -1;
    if (fd < 0) return;
    fds_[b] = pollfd{fd, POLLIN, 0};
    buses_[b] = buses[b];
  }
  count_ = buses.size();
  usable_ = true;
}

std::uint64_t CanWaitSet::wait(std::chrono::nanoseconds timeout) noexcept {
  if (!usable_) return 0;
  std::uint64_t ready = 0;
  for (std::size_t b = 0; b < count_; ++b) {
    if (buses_[b]->has_buffered()) ready |= std::uint64_t{1} << b;
  }
  const std::int64_t ns = ready != 0 || timeout.count() < 0 ? 0 : timeout.count();
  const timespec ts{static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)};
  const int n = ::ppoll(fds_.data(), static_cast<nfds_t>(count_), &ts, nullptr);
  if (n <= 0) return ready;  // timeout, or EINTR: the caller looks again within its bound
  for (std::size_t b = 0; b < count_; ++b) {
    if ((fds_[b].revents & (POLLIN | POLLERR | POLLHUP)) != 0) ready |= std::uint64_t{1} << b;
  }
  return ready;
}

}  // namespace comand::hal
