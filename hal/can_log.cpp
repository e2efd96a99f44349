#include "hal/can_log.hpp"

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace comand::hal {

namespace {

// Stuff-bit state between bits: 0 before the first bit, else 1 + 5 * last bit + (run length - 1)
// for a run of 1..5 equal bits (a stuff bit, the complement, starts a new run of 1).
constexpr int kStuffStates = 11;

constexpr std::uint8_t stuff_push(std::uint8_t state, int b, unsigned& stuffed) noexcept {
  if (state != 0 && (state - 1) / 5 == b) {
    const int run = (state - 1) % 5 + 1;
    if (run + 1 == 5) {
      ++stuffed;
      return static_cast<std::uint8_t>(1 + 5 * (1 - b));  // the stuff bit: a run of 1 of !b
    }
    return static_cast<std::uint8_t>(state + 1);
  }
  return static_cast<std::uint8_t>(1 + 5 * b);
}

// Per state and byte (MSB first): the state after it and the stuff bits inserted in it.
struct StuffStep {
  std::uint8_t state;
  std::uint8_t stuffed;
};
struct StuffTable {
  StuffStep step[kStuffStates][256];
};
constexpr StuffTable make_stuff_table() noexcept {
  StuffTable t{};
  for (int s = 0; s < kStuffStates; ++s) {
    for (int v = 0; v < 256; ++v) {
      unsigned stuffed = 0;
      auto st = static_cast<std::uint8_t>(s);
      for (int i = 7; i >= 0; --i) st = stuff_push(st, (v >> i) & 1, stuffed);
      t.step[s][v] = StuffStep{st, static_cast<std::uint8_t>(stuffed)};
    }
  }
  return t;
}
constexpr StuffTable kStuff = make_stuff_table();

// CRC-15/CAN (polynomial 0x4599), one byte at a time, MSB first.
struct CrcTable {
  std::uint16_t v[256];
};
constexpr CrcTable make_crc_table() noexcept {
  CrcTable t{};
  for (int i = 0; i < 256; ++i) {
    auto crc = static_cast<std::uint16_t>(i << 7);
    for (int k = 0; k < 8; ++k) {
      const bool top = ((crc >> 14) & 1) != 0;
      crc = static_cast<std::uint16_t>((crc << 1) & 0x7FFF);
      if (top) crc ^= 0x4599;
    }
    t.v[i] = crc;
  }
  return t;
}
constexpr CrcTable kCrc = make_crc_table();

// The frame's bits from SOF on, MSB first, counting stuff bits and (until the CRC field) the
// CRC-15: single bits where fields are not byte aligned, whole bytes through the tables.
struct Stuffer {
  unsigned bits = 0, stuffed = 0;
  std::uint8_t state = 0;
  std::uint16_t crc = 0;
  bool in_crc_region = true;
  std::uint32_t pending = 0;  // bits not yet processed (MSB first), `npending` (< 8) of them
  int npending = 0;
  void bit(int b) noexcept {
    pending = (pending << 1) | static_cast<std::uint32_t>(b);
    if (++npending == 8) flush_byte();
  }
  void byte(std::uint8_t v) noexcept {
    pending = (pending << 8) | v;
    npending += 8;
    flush_byte();
  }
  void flush_byte() noexcept {  // the oldest 8 pending bits
    const auto v = static_cast<std::uint8_t>((pending >> (npending - 8)) & 0xFF);
    if (in_crc_region) crc = static_cast<std::uint16_t>(((crc << 8) & 0x7FFF) ^ kCrc.v[((crc >> 7) ^ v) & 0xFF]);
    const StuffStep& s = kStuff.step[state][v];
    state = s.state;
    stuffed += s.stuffed;
    bits += 8;
    npending -= 8;
    pending &= (1U << npending) - 1U;
  }
  void drain() noexcept {  // the pending bits one at a time
    for (int i = npending - 1; i >= 0; --i) {
      const int b = static_cast<int>((pending >> i) & 1U);
      if (in_crc_region) {
        const int top = (crc >> 14) & 1;
        crc = static_cast<std::uint16_t>((crc << 1) & 0x7FFF);
        if ((top ^ b) != 0) crc ^= 0x4599;
      }
      state = stuff_push(state, b, stuffed);
      ++bits;
    }
    pending = 0;
    npending = 0;
  }
  void field(std::uint32_t v, int n) noexcept {  // n <= 24
    pending = (pending << n) | (v & ((1U << n) - 1U));
    npending += n;
    while (npending >= 8) flush_byte();
  }
};

}  // namespace

unsigned classic_frame_bits_exact(const CanFrame& f) noexcept {
  Stuffer s;
  const bool ext = f.is_extended();
  const bool rtr = (f.flags & CanFrame::kRemote) != 0;
  const unsigned len = f.len > 8 ? 8 : f.len;
  const std::uint32_t r = rtr ? 1U : 0U;
  if (ext) {
    s.field((f.id >> 18) << 2 | 3U, 14);                      // SOF 0, base id, SRR 1, IDE 1
    s.field(f.id & 0x3FFFF, 18);                              // id extension
    s.field(r << 6 | len, 7);                                 // RTR, r1 0, r0 0, DLC
  } else {
    s.field((f.id & 0x7FF) << 7 | r << 6 | len, 19);          // SOF 0, id, RTR, IDE 0, r0 0, DLC
  }
  if (!rtr) {
    for (unsigned i = 0; i < len; ++i) s.byte(f.data[i]);
  }
  s.drain();  // the CRC covers every bit so far
  s.in_crc_region = false;
  const std::uint16_t crc = s.crc;
  s.field(crc, 15);
  s.drain();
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
