#include "hal/can_log.hpp"

#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace comand::hal {

namespace {

// Bit writer that counts the stuff bits a CAN controller inserts (after 5 equal bits).
struct Stuffer {
  unsigned bits = 0, stuffed = 0, run = 0;
  int last = -1;
  std::uint16_t crc = 0;
  bool in_crc_region = true;
  void bit(int b) noexcept {
    if (in_crc_region) {
      const int top = (crc >> 14) & 1;
      crc = static_cast<std::uint16_t>((crc << 1) & 0x7FFF);
      if ((top ^ b) != 0) crc ^= 0x4599;  // CRC-15 polynomial
    }
    push(b);
  }
  void push(int b) noexcept {
    ++bits;
    if (b == last) {
      if (++run == 5) {
        ++stuffed;  // the complement goes out, and starts a new run
        last = !b;
        run = 1;
      }
    } else {
      last = b;
      run = 1;
    }
  }
  void field(std::uint32_t v, int n) noexcept {
    for (int i = n - 1; i >= 0; --i) bit(static_cast<int>((v >> i) & 1U));
  }
};

}  // namespace

unsigned classic_frame_bits_exact(const CanFrame& f) noexcept {
  Stuffer s;
  const bool ext = f.is_extended();
  const bool rtr = (f.flags & CanFrame::kRemote) != 0;
  s.bit(0);  // SOF
  if (ext) {
    s.field(f.id >> 18, 11);
    s.bit(1);  // SRR
    s.bit(1);  // IDE
    s.field(f.id & 0x3FFFF, 18);
    s.bit(rtr ? 1 : 0);
    s.field(0, 2);  // r1, r0
  } else {
    s.field(f.id, 11);
    s.bit(rtr ? 1 : 0);
    s.field(0, 2);  // IDE, r0
  }
  const unsigned len = f.len > 8 ? 8 : f.len;
  s.field(len, 4);
  if (!rtr) {
    for (unsigned i = 0; i < len; ++i) s.field(f.data[i], 8);
  }
  s.in_crc_region = false;
  const std::uint16_t crc = s.crc;
  s.field(crc, 15);
  // CRC delimiter, ACK slot, ACK delimiter, EOF (7), intermission (3): not stuffed.
  return s.bits + s.stuffed + 1 + 2 + 7 + 3;
}

unsigned frame_bits(const CanFrame& f, unsigned& data_bits) noexcept {
  if (!f.is_fd()) {
    data_bits = 0;
    return classic_frame_bits_exact(f);
  }
  const FrameBits b = worst_case_frame_bits(true, (f.flags & CanFrame::kBrs) != 0, f.is_extended(), f.len);
  data_bits = b.data_bits;
  return b.nominal_bits;
}

std::size_t format_candump(const CanFrame& f, std::int64_t time_ns, const char* iface, std::span<char> out) noexcept {
  if (out.empty()) return 0;
  const std::int64_t us = time_ns / 1000;
  int n = std::snprintf(out.data(), out.size(), "(%lld.%06lld) %s ", static_cast<long long>(us / 1'000'000),
                        static_cast<long long>(us % 1'000'000), iface);
  auto put = [&](const char* fmt, unsigned v) {
    if (n < 0 || static_cast<std::size_t>(n) >= out.size()) return;
    n += std::snprintf(out.data() + n, out.size() - static_cast<std::size_t>(n), fmt, v);
  };
  put(f.is_extended() ? "%08X" : "%03X", f.id);
  if (f.is_fd()) {
    put("##%X", static_cast<unsigned>(((f.flags & CanFrame::kBrs) != 0 ? 1 : 0) | ((f.flags & CanFrame::kEsi) != 0 ? 2 : 0)));
  } else {
    put("#", 0);
  }
  if ((f.flags & CanFrame::kRemote) != 0) {
    put("R", 0);
  } else {
    for (unsigned i = 0; i < f.len && i < f.data.size(); ++i) put("%02X", f.data[i]);
  }
  if (n < 0) return 0;
  return static_cast<std::size_t>(n) < out.size() ? static_cast<std::size_t>(n) : out.size() - 1;
}

CanLog::CanLog(const std::filesystem::path& file, std::function<std::int64_t()> clock, bool lossless)
    : file_(file), clock_(std::move(clock)), lossless_(lossless), ring_(kCapacity) {
  out_ = std::fopen(file.c_str(), "w");
  if (out_ == nullptr) {
    throw std::runtime_error(file.string() + ": cannot open the CAN log for writing: " + std::strerror(errno));
  }
  writer_ = std::thread([this] { run(); });
}

CanLog::~CanLog() {
  stop_.store(true, std::memory_order_release);
  if (writer_.joinable()) writer_.join();
  if (out_ != nullptr) std::fclose(out_);
}

int CanLog::add_bus(const std::string& iface) {
  ifaces_.push_back(iface);
  return static_cast<int>(ifaces_.size()) - 1;
}

bool CanLog::record(int bus, const CanFrame& f) noexcept {
  const std::uint64_t head = head_.load(std::memory_order_relaxed);
  while (lossless_ && head - tail_.load(std::memory_order_acquire) >= kCapacity) std::this_thread::yield();
  if (head - tail_.load(std::memory_order_acquire) >= kCapacity) {
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  ring_[head % kCapacity] = Record{f, clock_ ? clock_() : 0, bus};
  head_.store(head + 1, std::memory_order_release);
  return true;
}

void CanLog::run() {
  char line[256];
  bool dirty = false;
  for (;;) {
    const std::uint64_t head = head_.load(std::memory_order_acquire);
    std::uint64_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head) {
      if (dirty) {
        std::fflush(out_);
        dirty = false;
      }
      flushed_.store(tail, std::memory_order_release);
      if (stop_.load(std::memory_order_acquire) && head_.load(std::memory_order_acquire) == tail) break;
      // 50 ms: the ring holds 32768 frames (~0.5 s of the 16-bus plan at 1 kHz). Every wake-up
      // costs: in the TCG VM of the HIL test ~0.7 ms of system time each (a 1 ms poll woke this
      // thread ~55 times per control cycle; at 10 ms it still took 26 s of a 326 s run).
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      continue;
    }
    for (; tail != head; ++tail) {
      const Record& r = ring_[tail % kCapacity];
      const char* iface = r.bus >= 0 && static_cast<std::size_t>(r.bus) < ifaces_.size() ? ifaces_[static_cast<std::size_t>(r.bus)].c_str() : "can?";
      const std::size_t n = format_candump(r.frame, r.time_ns, iface, line);
      line[n] = '\n';
      std::fwrite(line, 1, n + 1, out_);
    }
    dirty = true;
    tail_.store(tail, std::memory_order_release);
  }
  std::fflush(out_);
}

void CanLog::flush() {
  // Until every frame recorded so far is written and flushed by the writer.
  const std::uint64_t target = head_.load(std::memory_order_acquire);
  while (flushed_.load(std::memory_order_acquire) < target) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

LoggingTransport::LoggingTransport(CanTransport& inner, CanLog* log, const std::string& iface)
    : inner_(inner), log_(log) {
  if (log_ != nullptr) bus_ = log_->add_bus(iface);
}

void LoggingTransport::count(const CanFrame& f) noexcept {
  unsigned data = 0;
  const unsigned nominal = frame_bits(f, data);
  frames_.fetch_add(1, std::memory_order_relaxed);
  nominal_bits_.fetch_add(nominal, std::memory_order_relaxed);
  data_bits_.fetch_add(data, std::memory_order_relaxed);
  if (log_ != nullptr) (void)log_->record(bus_, f);
}

const char* to_string(BusState s) noexcept {
  switch (s) {
    case BusState::kErrorActive: return "error active";
    case BusState::kErrorWarning: return "error warning";
    case BusState::kErrorPassive: return "error passive";
    case BusState::kBusOff: return "bus off";
  }
  return "?";
}

void LoggingTransport::mirror() noexcept {
  const CanCounters& c = inner_.counters();
  tx_dropped_.store(c.tx_dropped, std::memory_order_relaxed);
  tx_errors_.store(c.tx_errors, std::memory_order_relaxed);
  rx_dropped_.store(c.rx_dropped, std::memory_order_relaxed);
  error_frames_.store(c.error_frames, std::memory_order_relaxed);
  bus_off_.store(c.bus_off, std::memory_order_relaxed);
  error_passive_.store(c.error_passive, std::memory_order_relaxed);
  restarted_.store(c.restarted, std::memory_order_relaxed);
  state_.store(static_cast<std::uint8_t>(inner_.bus_state()), std::memory_order_relaxed);
}

CanStatus LoggingTransport::send(const CanFrame& frame) noexcept {
  const CanStatus s = inner_.send(frame);
  if (s == CanStatus::kOk) count(frame);
  if (s != CanStatus::kOk) mirror();
  return s;
}

CanStatus LoggingTransport::receive(CanFrame& out, std::chrono::nanoseconds timeout) noexcept {
  const CanStatus s = inner_.receive(out, timeout);
  if (s == CanStatus::kOk) count(out);
  return s;
}

bool LoggingTransport::poll_event(CanBusEvent& out) noexcept {
  const bool got = inner_.poll_event(out);
  mirror();  // the master polls events once per cycle: the copy is at most one cycle old
  return got;
}

BusTraffic LoggingTransport::traffic() const noexcept {
  BusTraffic t;
  t.frames = frames_.load(std::memory_order_relaxed);
  t.nominal_bits = nominal_bits_.load(std::memory_order_relaxed);
  t.data_bits = data_bits_.load(std::memory_order_relaxed);
  t.tx_dropped = tx_dropped_.load(std::memory_order_relaxed);
  t.tx_errors = tx_errors_.load(std::memory_order_relaxed);
  t.rx_dropped = rx_dropped_.load(std::memory_order_relaxed);
  t.error_frames = error_frames_.load(std::memory_order_relaxed);
  t.bus_off = bus_off_.load(std::memory_order_relaxed);
  t.error_passive = error_passive_.load(std::memory_order_relaxed);
  t.restarted = restarted_.load(std::memory_order_relaxed);
  t.state = static_cast<BusState>(state_.load(std::memory_order_relaxed));
  return t;
}

}  // namespace comand::hal
