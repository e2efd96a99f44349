// libFuzzer target: every CAN frame decoder of the HAL (NMT, SYNC, heartbeat, EMCY + text, SDO
// both directions, SocketCAN error frames, the SDO client) and the emulated drive's frame handling
// (SDO server, NMT, RPDO) against arbitrary frames; the EDS/DCF parser against the raw input as
// text (it may only throw std::runtime_error). Built and run by run_fuzz.sh (ctest
// hal_fuzz_smoke) with clang -fsanitize=fuzzer,address,undefined.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

#include "hal/can_frame.hpp"
#include "hal/canopen.hpp"
#include "hal/cia402.hpp"
#include "hal/eds.hpp"
#include "hal/inproc_bus.hpp"
#include "hal/socketcan.hpp"
#include "sim/drives/emulated_node.hpp"

using namespace comand;

namespace {

// Sink transport: accepts and forgets every frame.
struct Sink final : hal::CanTransport {
  hal::CanCounters c;
  hal::CanStatus send(const hal::CanFrame& f) noexcept override {
    return hal::is_well_formed(f) ? hal::CanStatus::kOk : hal::CanStatus::kInvalidFrame;
  }
  hal::CanStatus receive(hal::CanFrame&, std::chrono::nanoseconds) noexcept override { return hal::CanStatus::kWouldBlock; }
  hal::CanStatus set_filters(std::span<const hal::CanFilter>) noexcept override { return hal::CanStatus::kOk; }
  bool poll_event(hal::CanBusEvent&) noexcept override { return false; }
  hal::BusState bus_state() const noexcept override { return hal::BusState::kErrorActive; }
  const hal::CanCounters& counters() const noexcept override { return c; }
  bool fd_enabled() const noexcept override { return true; }
};

hal::CanFrame frame_from(const std::uint8_t* d, std::size_t n) {
  hal::CanFrame f;
  if (n < 4) return f;
  f.id = (static_cast<std::uint32_t>(d[0]) | static_cast<std::uint32_t>(d[1]) << 8) & 0x7FF;
  f.flags = d[2] & (hal::CanFrame::kFd | hal::CanFrame::kBrs | hal::CanFrame::kRemote);
  f.len = static_cast<std::uint8_t>(d[3] % 65);
  const std::size_t avail = n - 4 < f.len ? n - 4 : f.len;
  std::memcpy(f.data.data(), d + 4, avail);
  return f;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static Sink sink;
  static sim::EmulatedDrive drive(sink, 5, hal::cia402::JointScaling{});
  static bool booted = false;
  if (!booted) {
    drive.power_on(0);
    booted = true;
  }
  try {
    const hal::eds::DeviceDescription d = hal::eds::parse(std::string(reinterpret_cast<const char*>(data), size), "fuzz.eds");
    (void)d.vendor_id();
    (void)d.rpdo_count();
    (void)d.value(0x1000, 0, 5);
  } catch (const std::runtime_error&) {
  }
  std::int64_t t = 0;
  // A stream of frames, each prefixed by its 4-byte header and up to 64 data bytes.
  std::size_t pos = 0;
  while (pos + 4 <= size) {
    const std::size_t len = data[pos + 3] % 65;
    const std::size_t take = (size - pos < 4 + len) ? size - pos : 4 + len;
    hal::CanFrame f = frame_from(data + pos, take);
    pos += take;
    std::uint8_t node = 0, counter = 0;
    hal::canopen::NmtCommand cmd{};
    hal::canopen::NmtState st{};
    hal::canopen::Emcy e;
    hal::canopen::SdoMessage m;
    (void)hal::canopen::parse_nmt(f, cmd, node);
    (void)hal::canopen::parse_sync(f, counter);
    (void)hal::canopen::parse_heartbeat(f, node, st);
    if (hal::canopen::parse_emcy(f, node, e) == hal::canopen::Parse::kOk) {
      char text[96];
      (void)hal::canopen::format_emcy(e, text);
    }
    const std::uint8_t sdo_node = static_cast<std::uint8_t>(f.id & 0x7F);
    (void)hal::canopen::parse_sdo(f, sdo_node, true, m);
    (void)hal::canopen::parse_sdo(f, sdo_node, false, m);
    (void)hal::canopen::sdo_abort_text(hal::canopen::read_le(f.payload(), 4, 4));
    (void)hal::cia402::decode_statusword(static_cast<std::uint16_t>(hal::canopen::read_le(f.payload(), 0, 2)));
    std::array<std::uint8_t, 8> ed{};
    std::memcpy(ed.data(), f.data.data(), 8);
    std::array<hal::CanBusEvent, 4> ev{};
    (void)hal::decode_error_frame(f.id | static_cast<std::uint32_t>(f.flags) << 24, ed, ev);
    // The SDO client fed arbitrary replies.
    hal::canopen::SdoClient client(sink, 5, 1000);
    (void)client.start_upload(0x6041, 0, t);
    (void)client.on_frame(f);
    (void)client.poll(t + 2000);
    // The emulated drive: SDO server, NMT, RPDO parsing, SYNC handling.
    if (f.id == hal::canopen::kSyncCobId) {
      drive.on_sync(counter, t);
    } else {
      drive.on_frame(f, t);
    }
    t += 1'000'000;
    drive.poll(t);
  }
  return 0;
}
