#pragma once
// Traffic recording and measurement of a bus, as seen by one endpoint:
//   * format_candump(): one frame as a `candump -L` line ("(1.000100) can0 181#0102..."; CAN FD
//     "ID##<flags>DATA"), readable by can-utils (canplayer, log2asc) and Wireshark/tshark;
//   * CanLog: a file of such lines for every frame a set of transports sends or receives; the
//     real-time side copies frames into a fixed ring (record() is noexcept, allocation- and
//     lock-free), a writer thread formats and writes them;
//   * LoggingTransport: wraps a CanTransport and records what passes through it, and counts the
//     exact bits on the wire (classic frames: stuff bits from the frame's own bit pattern and its
//     CRC; FD frames: the worst case) for the measured bus load.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "hal/can_frame.hpp"
#include "hal/can_transport.hpp"

namespace comand::hal {

// Bits a classic frame occupies on the wire: SOF to the end of the intermission, with the stuff
// bits of its actual content (CRC-15 included). Extended and remote frames too. Real-time safe.
[[nodiscard]] unsigned classic_frame_bits_exact(const CanFrame& f) noexcept;
// Exact for classic frames, the worst case (worst_case_frame_bits) for FD frames; `data_bits`
// returns the part sent at the data bit rate (BRS), 0 for classic. Real-time safe.
[[nodiscard]] unsigned frame_bits(const CanFrame& f, unsigned& data_bits) noexcept;

// "(sec.usec) iface ID#DATA" without a newline into out; returns the length. Real-time safe.
std::size_t format_candump(const CanFrame& f, std::int64_t time_ns, const char* iface, std::span<char> out) noexcept;

class CanLog {
 public:
  // Opens (truncates) the file; throws std::runtime_error naming it. clock: the frame time in ns
  // (the control clock; lockstep simulation gives simulated time).
  // lossless: record() waits for the writer when the ring is full instead of dropping (lockstep
  // simulation and tests, where the producer outruns the disk; never on a real-time thread).
  CanLog(const std::filesystem::path& file, std::function<std::int64_t()> clock, bool lossless = false);
  ~CanLog();
  CanLog(const CanLog&) = delete;
  CanLog& operator=(const CanLog&) = delete;

  // Configuration time: a bus name as it appears in the log (the interface). Returns its id.
  int add_bus(const std::string& iface);
  // Real-time side, one producer thread. False (counted in dropped()) if the ring is full.
  bool record(int bus, const CanFrame& f) noexcept;
  // Blocks until every recorded frame is written and the file flushed (not real-time).
  void flush();
  [[nodiscard]] std::uint64_t recorded() const noexcept { return head_.load(std::memory_order_relaxed); }
  [[nodiscard]] std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }
  [[nodiscard]] const std::filesystem::path& file() const noexcept { return file_; }

 private:
  struct Record {
    CanFrame frame;
    std::int64_t time_ns;
    int bus;
  };
  static constexpr std::size_t kCapacity = 1 << 15;
  void run();
  std::filesystem::path file_;
  std::function<std::int64_t()> clock_;
  bool lossless_ = false;
  std::FILE* out_ = nullptr;
  std::vector<std::string> ifaces_;
  std::vector<Record> ring_;
  std::atomic<std::uint64_t> head_{0}, tail_{0}, dropped_{0}, flushed_{0};
  std::atomic<bool> stop_{false};
  std::thread writer_;
};

// Per-bus traffic measured at an endpoint, and the endpoint's error counters and bus state as
// of its last send/receive/poll_event (copied so that any thread may read them).
struct BusTraffic {
  std::uint64_t frames = 0;
  std::uint64_t nominal_bits = 0;  // bits at the nominal rate
  std::uint64_t data_bits = 0;     // bits at the FD data rate
  std::uint64_t tx_dropped = 0, tx_errors = 0, rx_dropped = 0, error_frames = 0;
  std::uint64_t bus_off = 0, error_passive = 0, restarted = 0;
  BusState state = BusState::kErrorActive;
};
[[nodiscard]] const char* to_string(BusState s) noexcept;

class LoggingTransport final : public CanTransport {
 public:
  // log may be null (measurement only).
  LoggingTransport(CanTransport& inner, CanLog* log, const std::string& iface);
  CanStatus send(const CanFrame& frame) noexcept override;
  CanStatus receive(CanFrame& out, std::chrono::nanoseconds timeout) noexcept override;
  CanStatus set_filters(std::span<const CanFilter> filters) noexcept override { return inner_.set_filters(filters); }
  bool poll_event(CanBusEvent& out) noexcept override;
  BusState bus_state() const noexcept override { return inner_.bus_state(); }
  const CanCounters& counters() const noexcept override { return inner_.counters(); }
  bool fd_enabled() const noexcept override { return inner_.fd_enabled(); }
  int wait_handle() const noexcept override { return inner_.wait_handle(); }
  bool has_buffered() const noexcept override { return inner_.has_buffered(); }
  // Frames and bits sent and received through this endpoint so far (atomic reads: any thread).
  [[nodiscard]] BusTraffic traffic() const noexcept;

 private:
  void count(const CanFrame& f) noexcept;
  void mirror() noexcept;
  CanTransport& inner_;
  CanLog* log_;
  int bus_ = -1;
  std::atomic<std::uint64_t> frames_{0}, nominal_bits_{0}, data_bits_{0};
  std::atomic<std::uint64_t> tx_dropped_{0}, tx_errors_{0}, rx_dropped_{0}, error_frames_{0}, bus_off_{0}, error_passive_{0}, restarted_{0};
  std::atomic<std::uint8_t> state_{0};
};

}  // namespace comand::hal
