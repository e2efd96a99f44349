#include "hal/socketcan.hpp"

#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace comand::hal {

struct SocketCanTransport::Slot {
  canfd_frame raw;
  iovec iov;
  alignas(cmsghdr) char control[kControlBytes];
};
static_assert(CMSG_SPACE(sizeof(timespec)) + CMSG_SPACE(sizeof(std::uint32_t)) <= 64);

namespace {


[[noreturn]] void fail(const std::string& iface, const char* what, int err) {
  throw std::runtime_error("SocketCAN interface '" + iface + "': " + what + " failed: " +
                           std::strerror(err));
}

}  // namespace

bool SocketCanTransport::kernel_supports_can() noexcept {
  const int s = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
  if (s < 0) return false;
  ::close(s);
  return true;
}

SocketCanTransport::SocketCanTransport(const SocketCanOptions& options)
    : options_(options), slots_(std::make_unique<Slot[]>(kBatch)) {
  if (options_.interface.empty() || options_.interface.size() >= IFNAMSIZ) {
    throw std::runtime_error("SocketCAN interface name '" + options_.interface +
                             "' is invalid: expected 1.." + std::to_string(IFNAMSIZ - 1) +
                             " characters");
  }
  fd_ = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd_ < 0) fail(options_.interface, "socket(PF_CAN, SOCK_RAW, CAN_RAW)", errno);
  try {
    const unsigned index = ::if_nametoindex(options_.interface.c_str());
    if (index == 0) fail(options_.interface, "if_nametoindex", errno);
    const int on = 1;
    if (options_.fd &&
        ::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof(on)) != 0) {
      fail(options_.interface, "setsockopt(CAN_RAW_FD_FRAMES)", errno);
    }
    const can_err_mask_t err_mask = CAN_ERR_TX_TIMEOUT | CAN_ERR_CRTL | CAN_ERR_PROT |
                                    CAN_ERR_ACK | CAN_ERR_BUSOFF | CAN_ERR_BUSERROR |
                                    CAN_ERR_RESTARTED;
    if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof(err_mask)) != 0) {
      fail(options_.interface, "setsockopt(CAN_RAW_ERR_FILTER)", errno);
    }
    if (options_.receive_own_messages &&
        ::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &on, sizeof(on)) != 0) {
      fail(options_.interface, "setsockopt(CAN_RAW_RECV_OWN_MSGS)", errno);
    }
    if (::setsockopt(fd_, SOL_SOCKET, SO_RXQ_OVFL, &on, sizeof(on)) != 0) {
      fail(options_.interface, "setsockopt(SO_RXQ_OVFL)", errno);
    }
    // Kernel timestamps are best effort (not every kernel/driver provides them).
    (void)::setsockopt(fd_, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof(on));
    const int sndbuf = options_.send_buffer_bytes;  // the kernel clamps to its minimum
    if (::setsockopt(fd_, SOL_SOCKET, SO_SNDBUF, &sndbuf, sizeof(sndbuf)) != 0) {
      fail(options_.interface, "setsockopt(SO_SNDBUF)", errno);
    }
    if (options_.receive_buffer_bytes > 0 &&
        ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &options_.receive_buffer_bytes,
                     sizeof(options_.receive_buffer_bytes)) != 0) {
      fail(options_.interface, "setsockopt(SO_RCVBUF)", errno);
    }
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = static_cast<int>(index);
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
      fail(options_.interface, "bind", errno);
    }
  } catch (...) {
    ::close(fd_);
    fd_ = -1;
    throw;
  }
}

SocketCanTransport::~SocketCanTransport() {
  if (fd_ >= 0) ::close(fd_);
}

CanStatus SocketCanTransport::send(const CanFrame& frame) noexcept {
  if (fd_ < 0) return CanStatus::kClosed;
  if (!is_well_formed(frame) || (frame.is_fd() && !options_.fd)) {
    ++counters_.tx_errors;
    return CanStatus::kInvalidFrame;
  }
  canfd_frame raw{};
  raw.can_id = frame.id | (frame.is_extended() ? CAN_EFF_FLAG : 0U) |
               ((frame.flags & CanFrame::kRemote) != 0 ? CAN_RTR_FLAG : 0U);
  raw.len = frame.len;
  std::size_t size = CAN_MTU;
  if (frame.is_fd()) {
    raw.flags = static_cast<std::uint8_t>(((frame.flags & CanFrame::kBrs) != 0 ? CANFD_BRS : 0) |
                                          CANFD_FDF);
    size = CANFD_MTU;
  }
  std::memcpy(raw.data, frame.data.data(), frame.len);
  const ssize_t n = ::write(fd_, &raw, size);
  if (n == static_cast<ssize_t>(size)) {
    ++counters_.tx_frames;
    return CanStatus::kOk;
  }
  const int err = n < 0 ? errno : EIO;
  counters_.last_errno = err;
  if (err == EAGAIN || err == EWOULDBLOCK || err == ENOBUFS) {
    ++counters_.tx_dropped;  // never wait: next cycle sends fresh data
    return CanStatus::kWouldBlock;
  }
  ++counters_.tx_errors;
  if (err == ENETDOWN || state_ == BusState::kBusOff) return CanStatus::kBusOff;
  return CanStatus::kIoError;
}

void SocketCanTransport::push_event(CanBusEvent::Kind k, std::uint32_t detail,
                                    std::int64_t ts) noexcept {
  if (!events_.push(CanBusEvent{k, detail, ts})) ++counters_.events_dropped;
}

std::size_t decode_error_frame(std::uint32_t can_id, std::span<const std::uint8_t, 8> data,
                               std::span<CanBusEvent> out) noexcept {
  std::size_t n = 0;
  auto add = [&](CanBusEvent::Kind k, std::uint32_t detail) {
    if (n < out.size()) out[n++] = CanBusEvent{k, detail, 0};
  };
  const std::uint32_t cls = can_id & CAN_ERR_MASK;
  if ((cls & CAN_ERR_TX_TIMEOUT) != 0) add(CanBusEvent::Kind::kTxTimeout, cls);
  if ((cls & CAN_ERR_CRTL) != 0) {
    const std::uint8_t c = data[1];
    if ((c & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW)) != 0) {
      add(CanBusEvent::Kind::kRxOverflow, c);
    }
    if ((c & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0) {
      add(CanBusEvent::Kind::kErrorPassive, c);
    } else if ((c & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) != 0) {
      add(CanBusEvent::Kind::kErrorWarning, c);
    }
    if ((c & CAN_ERR_CRTL_ACTIVE) != 0) add(CanBusEvent::Kind::kBackToActive, c);
  }
  if ((cls & (CAN_ERR_PROT | CAN_ERR_ACK | CAN_ERR_BUSERROR)) != 0) {
    add(CanBusEvent::Kind::kProtocolError, cls | (static_cast<std::uint32_t>(data[2]) << 16) |
                                               (static_cast<std::uint32_t>(data[3]) << 24));
  }
  if ((cls & CAN_ERR_BUSOFF) != 0) add(CanBusEvent::Kind::kBusOff, cls);
  if ((cls & CAN_ERR_RESTARTED) != 0) add(CanBusEvent::Kind::kRestarted, cls);
  return n;
}

void SocketCanTransport::handle_error_frame(std::uint32_t can_id, const std::uint8_t* data,
                                            std::int64_t ts) noexcept {
  ++counters_.error_frames;
  std::array<std::uint8_t, 8> d{};
  std::memcpy(d.data(), data, 8);
  std::array<CanBusEvent, 8> evs{};
  const std::size_t n = decode_error_frame(can_id, d, evs);
  for (std::size_t i = 0; i < n; ++i) {
    switch (evs[i].kind) {
      case CanBusEvent::Kind::kBusOff:
        state_ = BusState::kBusOff;
        ++counters_.bus_off;
        break;
      case CanBusEvent::Kind::kErrorPassive:
        if (state_ != BusState::kBusOff) state_ = BusState::kErrorPassive;
        ++counters_.error_passive;
        break;
      case CanBusEvent::Kind::kErrorWarning:
        if (state_ == BusState::kErrorActive) state_ = BusState::kErrorWarning;
        break;
      case CanBusEvent::Kind::kRestarted:
        state_ = BusState::kErrorActive;
        ++counters_.restarted;
        break;
      case CanBusEvent::Kind::kBackToActive:
        state_ = BusState::kErrorActive;
        break;
      default:
        break;
    }
    push_event(evs[i].kind, evs[i].detail, ts);
  }
}

bool SocketCanTransport::fill(int& err) noexcept {
  mmsghdr msgs[kBatch];
  for (std::size_t i = 0; i < kBatch; ++i) {
    Slot& sl = slots_[i];
    sl.iov = iovec{&sl.raw, sizeof(sl.raw)};
    msgs[i] = mmsghdr{};
    msgs[i].msg_hdr.msg_iov = &sl.iov;
    msgs[i].msg_hdr.msg_iovlen = 1;
    msgs[i].msg_hdr.msg_control = sl.control;
    msgs[i].msg_hdr.msg_controllen = sizeof(sl.control);
  }
  for (;;) {
    const int n = ::recvmmsg(fd_, msgs, static_cast<unsigned>(kBatch), MSG_DONTWAIT, nullptr);
    if (n > 0) {
      for (int i = 0; i < n; ++i) {
        // Keep what each message brought: take() decodes them in order.
        lens_[static_cast<std::size_t>(i)] = msgs[i].msg_len;
        controllens_[static_cast<std::size_t>(i)] = msgs[i].msg_hdr.msg_controllen;
      }
      next_ = 0;
      count_ = static_cast<std::size_t>(n);
      return true;
    }
    err = n < 0 ? errno : EAGAIN;
    if (err != EINTR) return false;
  }
}

bool SocketCanTransport::take(std::size_t i, CanFrame& out) noexcept {
  Slot& sl = slots_[i];
  msghdr msg{};
  msg.msg_control = sl.control;
  msg.msg_controllen = controllens_[i];
  const std::size_t n = lens_[i];
  std::int64_t stamp = 0;
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level != SOL_SOCKET) continue;
    if (c->cmsg_type == SO_TIMESTAMPNS) {
      timespec t{};
      std::memcpy(&t, CMSG_DATA(c), sizeof(t));
      stamp = static_cast<std::int64_t>(t.tv_sec) * 1000000000 + t.tv_nsec;
    } else if (c->cmsg_type == SO_RXQ_OVFL) {
      std::uint32_t drops = 0;
      std::memcpy(&drops, CMSG_DATA(c), sizeof(drops));
      if (have_ovfl_ && drops != last_ovfl_) {
        const std::uint32_t delta = drops - last_ovfl_;
        counters_.rx_dropped += delta;
        push_event(CanBusEvent::Kind::kRxOverflow, delta, stamp);
      } else if (!have_ovfl_ && drops != 0) {
        counters_.rx_dropped += drops;
        push_event(CanBusEvent::Kind::kRxOverflow, drops, stamp);
      }
      last_ovfl_ = drops;
      have_ovfl_ = true;
    }
  }
  const canfd_frame& raw = sl.raw;
  if (n != CAN_MTU && n != CANFD_MTU) {
    ++counters_.rx_errors;  // cannot happen with raw sockets; count and skip
    return false;
  }
  if ((raw.can_id & CAN_ERR_FLAG) != 0) {
    handle_error_frame(raw.can_id, raw.data, stamp);
    return false;
  }
  out.flags = 0;
  if ((raw.can_id & CAN_EFF_FLAG) != 0) {
    out.flags |= CanFrame::kExtended;
    out.id = raw.can_id & CAN_EFF_MASK;
  } else {
    out.id = raw.can_id & CAN_SFF_MASK;
  }
  if ((raw.can_id & CAN_RTR_FLAG) != 0) out.flags |= CanFrame::kRemote;
  if (n == CANFD_MTU) {
    out.flags |= CanFrame::kFd;
    if ((raw.flags & CANFD_BRS) != 0) out.flags |= CanFrame::kBrs;
    if ((raw.flags & CANFD_ESI) != 0) out.flags |= CanFrame::kEsi;
  }
  out.len = raw.len > 64 ? 64 : raw.len;
  std::memcpy(out.data.data(), raw.data, out.len);
  out.timestamp_ns = stamp;
  ++counters_.rx_frames;
  return true;
}

CanStatus SocketCanTransport::receive(CanFrame& out, std::chrono::nanoseconds timeout) noexcept {
  if (fd_ < 0) return CanStatus::kClosed;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    while (next_ < count_) {
      if (take(next_++, out)) return CanStatus::kOk;
    }
    int err = 0;
    if (fill(err)) continue;
    if (err != EAGAIN && err != EWOULDBLOCK) {
      counters_.last_errno = err;
      return CanStatus::kIoError;
    }
    if (timeout.count() <= 0) return CanStatus::kWouldBlock;
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) return CanStatus::kTimeout;
    const auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - now);
    timespec ts{static_cast<time_t>(left.count() / 1000000000),
                static_cast<long>(left.count() % 1000000000)};
    pollfd p{fd_, POLLIN, 0};
    (void)::ppoll(&p, 1, &ts, nullptr);
  }
}

CanStatus SocketCanTransport::set_filters(std::span<const CanFilter> filters) noexcept {
  if (fd_ < 0) return CanStatus::kClosed;
  can_filter raw[64];
  if (filters.size() > 64) return CanStatus::kInvalidFrame;
  for (std::size_t i = 0; i < filters.size(); ++i) {
    raw[i].can_id = filters[i].id | (filters[i].extended ? CAN_EFF_FLAG : 0U);
    // Match the frame format exactly and data frames only (no remote requests).
    raw[i].can_mask = filters[i].mask | CAN_EFF_FLAG | CAN_RTR_FLAG;
  }
  const socklen_t len = static_cast<socklen_t>(filters.size() * sizeof(can_filter));
  if (::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, filters.empty() ? nullptr : raw, len) != 0) {
    counters_.last_errno = errno;
    return CanStatus::kIoError;
  }
  return CanStatus::kOk;
}

}  // namespace comand::hal
