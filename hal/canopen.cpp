#include "hal/canopen.hpp"

#include <cstdio>
#include <cstring>

namespace comand::hal::canopen {

const char* to_string(Parse p) noexcept {
  switch (p) {
    case Parse::kOk: return "ok";
    case Parse::kWrongId: return "wrong COB-ID";
    case Parse::kBadLength: return "bad length";
    case Parse::kBadValue: return "bad value";
    case Parse::kUnsupported: return "unsupported";
  }
  return "?";
}

std::uint32_t read_le(std::span<const std::uint8_t> bytes, std::size_t offset,
                      std::size_t size) noexcept {
  std::uint32_t v = 0;
  for (std::size_t i = 0; i < size && offset + i < bytes.size(); ++i) {
    v |= static_cast<std::uint32_t>(bytes[offset + i]) << (8 * i);
  }
  return v;
}

void write_le(std::span<std::uint8_t> bytes, std::size_t offset, std::size_t size,
              std::uint32_t value) noexcept {
  for (std::size_t i = 0; i < size && offset + i < bytes.size(); ++i) {
    bytes[offset + i] = static_cast<std::uint8_t>(value >> (8 * i));
  }
}

namespace {
CanFrame classic(std::uint32_t id, std::uint8_t len) noexcept {
  CanFrame f;
  f.id = id;
  f.len = len;
  return f;
}
bool is_plain_classic(const CanFrame& f) noexcept {
  return !f.is_fd() && !f.is_extended() && (f.flags & CanFrame::kRemote) == 0;
}
}  // namespace

// ---- NMT
const char* to_string(NmtState s) noexcept {
  switch (s) {
    case NmtState::kBootUp: return "boot-up";
    case NmtState::kStopped: return "stopped";
    case NmtState::kOperational: return "operational";
    case NmtState::kPreOperational: return "pre-operational";
  }
  return "?";
}

CanFrame make_nmt(NmtCommand cmd, std::uint8_t node) noexcept {
  CanFrame f = classic(kNmtCobId, 2);
  f.data[0] = static_cast<std::uint8_t>(cmd);
  f.data[1] = node;
  return f;
}

Parse parse_nmt(const CanFrame& f, NmtCommand& cmd, std::uint8_t& node) noexcept {
  if (f.id != kNmtCobId || !is_plain_classic(f)) return Parse::kWrongId;
  if (f.len != 2) return Parse::kBadLength;
  const std::uint8_t c = f.data[0];
  if (c != 0x01 && c != 0x02 && c != 0x80 && c != 0x81 && c != 0x82) return Parse::kBadValue;
  if (f.data[1] > 127) return Parse::kBadValue;
  cmd = static_cast<NmtCommand>(c);
  node = f.data[1];
  return Parse::kOk;
}

// ---- SYNC
CanFrame make_sync(std::uint8_t counter) noexcept {
  CanFrame f = classic(kSyncCobId, counter == 0 ? 0 : 1);
  f.data[0] = counter;
  return f;
}

Parse parse_sync(const CanFrame& f, std::uint8_t& counter) noexcept {
  if (f.id != kSyncCobId || !is_plain_classic(f)) return Parse::kWrongId;
  if (f.len == 0) {
    counter = 0;
    return Parse::kOk;
  }
  if (f.len != 1) return Parse::kBadLength;
  if (f.data[0] == 0 || f.data[0] > 240) return Parse::kBadValue;
  counter = f.data[0];
  return Parse::kOk;
}

// ---- Heartbeat
CanFrame make_heartbeat(std::uint8_t node, NmtState state) noexcept {
  CanFrame f = classic(heartbeat_cob_id(node), 1);
  f.data[0] = static_cast<std::uint8_t>(state);
  return f;
}

Parse parse_heartbeat(const CanFrame& f, std::uint8_t& node, NmtState& state) noexcept {
  if (f.id <= 0x700 || f.id > 0x77F || !is_plain_classic(f)) return Parse::kWrongId;
  if (f.len != 1) return Parse::kBadLength;
  const std::uint8_t s = f.data[0] & 0x7F;  // bit 7 is the node-guarding toggle
  if (s != 0x00 && s != 0x04 && s != 0x05 && s != 0x7F) return Parse::kBadValue;
  node = static_cast<std::uint8_t>(f.id - 0x700);
  state = static_cast<NmtState>(s);
  return Parse::kOk;
}

// ---- EMCY
CanFrame make_emcy(std::uint8_t node, const Emcy& e) noexcept {
  CanFrame f = classic(emcy_cob_id(node), 8);
  write_le(f.data, 0, 2, e.error_code);
  f.data[2] = e.error_register;
  std::memcpy(&f.data[3], e.vendor.data(), 5);
  return f;
}

Parse parse_emcy(const CanFrame& f, std::uint8_t& node, Emcy& e) noexcept {
  if (f.id <= 0x080 || f.id > 0x0FF || !is_plain_classic(f)) return Parse::kWrongId;
  if (f.len != 8) return Parse::kBadLength;
  node = static_cast<std::uint8_t>(f.id - 0x080);
  e.error_code = static_cast<std::uint16_t>(read_le(f.data, 0, 2));
  e.error_register = f.data[2];
  std::memcpy(e.vendor.data(), &f.data[3], 5);
  return Parse::kOk;
}

namespace {
struct CodeText {
  std::uint16_t code;
  const char* text;
};
constexpr CodeText kEmcyTexts[] = {
    {0x0000, "error reset or no error"},
    {0x1000, "generic error"},
    {0x2000, "current"},
    {0x2100, "current, device input side"},
    {0x2200, "current inside the device"},
    {0x2300, "current, device output side"},
    {0x2310, "continuous over-current"},
    {0x2320, "short circuit or earth leakage"},
    {0x3000, "voltage"},
    {0x3100, "mains voltage"},
    {0x3200, "voltage inside the device"},
    {0x3210, "DC link over-voltage"},
    {0x3220, "DC link under-voltage"},
    {0x3300, "output voltage"},
    {0x4000, "temperature"},
    {0x4100, "ambient temperature"},
    {0x4200, "device temperature"},
    {0x4210, "excess temperature, device"},
    {0x4310, "excess temperature, drive"},
    {0x5000, "device hardware"},
    {0x6000, "device software"},
    {0x6100, "internal software"},
    {0x6200, "user software"},
    {0x6300, "data set"},
    {0x7000, "additional modules"},
    {0x7300, "sensor"},
    {0x7305, "incremental sensor 1 fault"},
    {0x7500, "communication (drive side)"},
    {0x8000, "monitoring"},
    {0x8100, "communication"},
    {0x8110, "CAN overrun (objects lost)"},
    {0x8120, "CAN in error passive mode"},
    {0x8130, "life guard or heartbeat error"},
    {0x8140, "recovered from bus off"},
    {0x8150, "CAN-ID collision"},
    {0x8200, "protocol error"},
    {0x8210, "PDO not processed due to length error"},
    {0x8220, "PDO length exceeded"},
    {0x8240, "unexpected SYNC data length"},
    {0x8250, "RPDO timeout"},
    {0x8400, "velocity controller"},
    {0x8500, "position controller"},
    {0x8611, "following error"},
    {0x9000, "external error"},
    {0xF000, "additional functions"},
    {0xFF00, "device specific"},
};
const char* find_text(std::uint16_t code) noexcept {
  for (const CodeText& c : kEmcyTexts) {
    if (c.code == code) return c.text;
  }
  return nullptr;
}
}  // namespace

const char* emcy_code_text(std::uint16_t code) noexcept {
  if (const char* t = find_text(code)) return t;
  if (const char* t = find_text(code & 0xFFF0)) return t;
  if (const char* t = find_text(code & 0xFF00)) return t;
  if ((code & 0xFF00) == 0xFF00) return "device specific";
  if (const char* t = find_text(code & 0xF000)) return t;
  return "unknown error code";
}

std::size_t format_emcy(const Emcy& e, std::span<char> out) noexcept {
  if (out.empty()) return 0;
  static constexpr const char* kBits[8] = {"generic", "current",        "voltage",  "temperature",
                                           "communication", "device profile", "reserved",
                                           "manufacturer"};
  char reg[128] = "";
  std::size_t pos = 0;
  for (int b = 0; b < 8; ++b) {
    if ((e.error_register & (1U << b)) == 0) continue;
    const int n = std::snprintf(reg + pos, sizeof(reg) - pos, "%s%s", pos == 0 ? "" : ", ", kBits[b]);
    if (n > 0) pos += static_cast<std::size_t>(n);
    if (pos >= sizeof(reg)) break;
  }
  const int n = std::snprintf(out.data(), out.size(), "0x%04X %s [register 0x%02X: %s]", e.error_code,
                              emcy_code_text(e.error_code), e.error_register,
                              pos == 0 ? "none" : reg);
  if (n < 0) return 0;
  return static_cast<std::size_t>(n) < out.size() ? static_cast<std::size_t>(n) : out.size() - 1;
}

// ---- SDO
const char* sdo_abort_text(std::uint32_t code) noexcept {
  switch (code) {
    case 0x05030000: return "toggle bit not alternated";
    case 0x05040000: return "SDO protocol timed out";
    case 0x05040001: return "client/server command specifier not valid or unknown";
    case 0x05040002: return "invalid block size (block mode only)";
    case 0x05040003: return "invalid sequence number (block mode only)";
    case 0x05040004: return "CRC error (block mode only)";
    case 0x05040005: return "out of memory";
    case 0x06010000: return "unsupported access to an object";
    case 0x06010001: return "attempt to read a write only object";
    case 0x06010002: return "attempt to write a read only object";
    case 0x06020000: return "object does not exist in the object dictionary";
    case 0x06040041: return "object cannot be mapped to the PDO";
    case 0x06040042: return "number and length of mapped objects exceed the PDO length";
    case 0x06040043: return "general parameter incompatibility";
    case 0x06040047: return "general internal incompatibility in the device";
    case 0x06060000: return "access failed due to a hardware error";
    case 0x06070010: return "data type does not match, length of service parameter does not match";
    case 0x06070012: return "data type does not match, length of service parameter too high";
    case 0x06070013: return "data type does not match, length of service parameter too low";
    case 0x06090011: return "sub-index does not exist";
    case 0x06090030: return "invalid value for parameter";
    case 0x06090031: return "value of parameter written too high";
    case 0x06090032: return "value of parameter written too low";
    case 0x08000000: return "general error";
    case 0x08000020: return "data cannot be transferred or stored to the application";
    case 0x08000021: return "data cannot be transferred because of local control";
    case 0x08000022: return "data cannot be transferred because of the present device state";
    default: return "unknown abort code";
  }
}

std::uint16_t sdo_block_crc(std::span<const std::uint8_t> data, std::uint16_t crc) noexcept {
  for (const std::uint8_t b : data) {
    crc = static_cast<std::uint16_t>(crc ^ (static_cast<std::uint16_t>(b) << 8));
    for (int i = 0; i < 8; ++i) {
      crc = (crc & 0x8000U) != 0 ? static_cast<std::uint16_t>((crc << 1) ^ 0x1021U) : static_cast<std::uint16_t>(crc << 1);
    }
  }
  return crc;
}

namespace {
// Block transfer frames (f: 8 zero bytes on the right COB-ID). False for other kinds.
bool make_sdo_block(const SdoMessage& m, CanFrame& f) noexcept {
  using K = SdoMessage::Kind;
  const auto crc_bit = static_cast<std::uint8_t>(m.crc ? 0x04 : 0);
  const auto unused = static_cast<std::uint8_t>((m.unused > 6 ? 6 : m.unused) << 2);
  auto mux = [&] {
    write_le(f.data, 1, 2, m.index);
    f.data[3] = m.subindex;
  };
  switch (m.kind) {
    case K::kBlockDownloadInitiate:
    case K::kBlockUploadResponse:
      f.data[0] = static_cast<std::uint8_t>(0xC0 | crc_bit | (m.size_known ? 0x02 : 0));
      mux();
      write_le(f.data, 4, 4, m.size_known ? m.value : 0);
      return true;
    case K::kBlockDownloadResponse:
      f.data[0] = static_cast<std::uint8_t>(0xA0 | crc_bit);
      mux();
      f.data[4] = m.blksize;
      return true;
    case K::kBlockUploadInitiate:
      f.data[0] = static_cast<std::uint8_t>(0xA0 | crc_bit);
      mux();
      f.data[4] = m.blksize;
      f.data[5] = m.pst;
      return true;
    case K::kBlockDownloadSegment:
    case K::kBlockUploadSegment:
      f.data[0] = static_cast<std::uint8_t>((m.last ? 0x80 : 0) | (m.seqno & 0x7F));
      std::memcpy(&f.data[1], m.segment.data(), 7);
      return true;
    case K::kBlockDownloadAck:
    case K::kBlockUploadAck:
      f.data[0] = 0xA2;
      f.data[1] = m.seqno;
      f.data[2] = m.blksize;
      return true;
    case K::kBlockDownloadEnd:
    case K::kBlockUploadEnd:
      f.data[0] = static_cast<std::uint8_t>(0xC1 | unused);
      write_le(f.data, 1, 2, m.crc16);
      return true;
    case K::kBlockDownloadEndResponse:
    case K::kBlockUploadEndResponse: f.data[0] = 0xA1; return true;
    case K::kBlockUploadStart: f.data[0] = 0xA3; return true;
    default: return false;
  }
}

// Block transfer commands (ccs/scs 5 and 6); the multiplexer, if any, is already in m.
Parse parse_sdo_block(const CanFrame& f, bool to_server, std::uint8_t cs, SdoMessage& m) noexcept {
  using K = SdoMessage::Kind;
  const std::uint8_t b0 = f.data[0];
  const bool crc = (b0 & 0x04) != 0;
  auto seq_ok = [](std::uint8_t v) { return v <= kSdoMaxBlockSize; };
  auto blk_ok = [](std::uint8_t v) { return v >= 1 && v <= kSdoMaxBlockSize; };
  // 0xC0 frames: to the server block download initiate / end, to the client block upload
  // response / end. 0xA0 frames: the other commands of both.
  if (cs == 6) {
    if ((b0 & 0x01) == 0) {           // initiate (to server) or initiate response (to client)
      if ((b0 & 0x18) != 0) return Parse::kBadValue;
      m.kind = to_server ? K::kBlockDownloadInitiate : K::kBlockUploadResponse;
      m.crc = crc;
      m.size_known = (b0 & 0x02) != 0;
      if (!m.size_known) m.value = 0;
      return Parse::kOk;
    }
    if ((b0 & 0x02) != 0) return Parse::kBadValue;
    m.kind = to_server ? K::kBlockDownloadEnd : K::kBlockUploadEnd;
    m.unused = static_cast<std::uint8_t>((b0 >> 2) & 0x07);
    if (m.unused > 6) return Parse::kBadValue;
    m.crc16 = static_cast<std::uint16_t>(read_le(f.data, 1, 2));
    m.index = 0;
    m.subindex = 0;
    m.value = 0;
    return Parse::kOk;
  }
  // The 0xA0 frames.
  const std::uint8_t ss = b0 & 0x03;
  if (ss == 0) {
    if ((b0 & 0x18) != 0) return Parse::kBadValue;
    m.crc = crc;
    m.blksize = f.data[4];
    if (!blk_ok(m.blksize)) return Parse::kBadValue;
    if (to_server) {
      m.kind = K::kBlockUploadInitiate;
      m.pst = f.data[5];
    } else {
      m.kind = K::kBlockDownloadResponse;
    }
    m.value = 0;
    return Parse::kOk;
  }
  if ((b0 & 0x1C) != 0) return Parse::kBadValue;
  m.index = 0;
  m.subindex = 0;
  m.value = 0;
  if (ss == 1) {
    m.kind = to_server ? K::kBlockUploadEndResponse : K::kBlockDownloadEndResponse;
    return Parse::kOk;
  }
  if (ss == 2) {
    m.kind = to_server ? K::kBlockUploadAck : K::kBlockDownloadAck;
    m.seqno = f.data[1];
    m.blksize = f.data[2];
    if (!seq_ok(m.seqno) || !blk_ok(m.blksize)) return Parse::kBadValue;
    return Parse::kOk;
  }
  if (!to_server) return Parse::kBadValue;
  m.kind = K::kBlockUploadStart;
  return Parse::kOk;
}
}  // namespace

Parse parse_sdo_block_segment(const CanFrame& f, std::uint8_t node, bool to_server, SdoMessage& m) noexcept {
  const std::uint32_t id = to_server ? sdo_rx_cob_id(node) : sdo_tx_cob_id(node);
  if (f.id != id || f.is_extended() || (f.flags & CanFrame::kRemote) != 0) return Parse::kWrongId;
  if (f.is_fd() || f.len != 8) return Parse::kBadLength;
  m = SdoMessage{};
  if (f.data[0] == 0x80 && read_le(f.data, 4, 4) != 0) {  // an abort, not segment 0 with c = 1
    m.kind = SdoMessage::Kind::kAbort;
    m.index = static_cast<std::uint16_t>(read_le(f.data, 1, 2));
    m.subindex = f.data[3];
    m.value = read_le(f.data, 4, 4);
    return Parse::kOk;
  }
  m.kind = to_server ? SdoMessage::Kind::kBlockDownloadSegment : SdoMessage::Kind::kBlockUploadSegment;
  m.seqno = f.data[0] & 0x7F;
  m.last = (f.data[0] & 0x80) != 0;
  m.segment_len = 7;
  std::memcpy(m.segment.data(), &f.data[1], 7);
  return m.seqno == 0 ? Parse::kBadValue : Parse::kOk;
}

CanFrame make_sdo(std::uint8_t node, const SdoMessage& m, bool abort_to_server) noexcept {
  using K = SdoMessage::Kind;
  const bool to_server = m.to_server() || (m.kind == K::kAbort && abort_to_server);
  CanFrame f = classic(to_server ? sdo_rx_cob_id(node) : sdo_tx_cob_id(node), 8);
  if (m.kind == K::kDownloadSegment || m.kind == K::kUploadSegment) {
    const std::uint8_t len = m.segment_len > 7 ? 7 : m.segment_len;
    // ccs 0 / scs 0
    f.data[0] = static_cast<std::uint8_t>((m.toggle ? 0x10 : 0) | ((7 - len) << 1) | (m.last ? 1 : 0));
    std::memcpy(&f.data[1], m.segment.data(), len);  // unused bytes stay zero
    return f;
  }
  if (m.kind == K::kDownloadSegmentAck || m.kind == K::kUploadSegmentRequest) {
    f.data[0] = static_cast<std::uint8_t>((m.kind == K::kDownloadSegmentAck ? 0x20 : 0x60) | (m.toggle ? 0x10 : 0));
    return f;
  }
  if (make_sdo_block(m, f)) return f;
  const std::uint8_t size = (m.size >= 1 && m.size <= 4) ? m.size : 4;
  const auto n_bits = static_cast<std::uint8_t>((4 - size) << 2);
  switch (m.kind) {
    case K::kDownloadRequest: f.data[0] = static_cast<std::uint8_t>(0x23 | n_bits); break;
    case K::kDownloadAck: f.data[0] = 0x60; break;
    case K::kUploadRequest: f.data[0] = 0x40; break;
    case K::kUploadResponse: f.data[0] = static_cast<std::uint8_t>(0x43 | n_bits); break;
    case K::kAbort: f.data[0] = 0x80; break;
    case K::kInitiateDownloadSegmented: f.data[0] = m.size_known ? 0x21 : 0x20; break;
    case K::kInitiateUploadSegmented: f.data[0] = m.size_known ? 0x41 : 0x40; break;
    default: break;
  }
  write_le(f.data, 1, 2, m.index);
  f.data[3] = m.subindex;
  std::uint32_t v = m.value;
  if (m.kind == K::kDownloadRequest || m.kind == K::kUploadResponse) {
    if (size < 4) v &= (1U << (8 * size)) - 1U;  // unused bytes are zero
  } else if (m.kind == K::kInitiateDownloadSegmented || m.kind == K::kInitiateUploadSegmented) {
    if (!m.size_known) v = 0;
  } else if (m.kind != K::kAbort) {
    v = 0;
  }
  write_le(f.data, 4, 4, v);
  return f;
}

Parse parse_sdo(const CanFrame& f, std::uint8_t node, bool to_server, SdoMessage& m) noexcept {
  using K = SdoMessage::Kind;
  const std::uint32_t id = to_server ? sdo_rx_cob_id(node) : sdo_tx_cob_id(node);
  if (f.id != id || f.is_extended() || (f.flags & CanFrame::kRemote) != 0) return Parse::kWrongId;
  if (f.is_fd() || f.len != 8) return Parse::kBadLength;
  const std::uint8_t b0 = f.data[0];
  const std::uint8_t cs = b0 >> 5;
  m = SdoMessage{};
  // Segments carry no multiplexer: bytes 1..7 are data.
  const bool segment = (to_server && cs == 0) || (!to_server && cs == 0);
  if (segment) {
    m.kind = to_server ? K::kDownloadSegment : K::kUploadSegment;
    m.toggle = (b0 & 0x10) != 0;
    m.last = (b0 & 0x01) != 0;
    m.segment_len = static_cast<std::uint8_t>(7 - ((b0 >> 1) & 0x07));
    std::memcpy(m.segment.data(), &f.data[1], 7);
    return Parse::kOk;
  }
  if ((to_server && cs == 3) || (!to_server && cs == 1)) {
    if ((b0 & 0x0F) != 0) return Parse::kBadValue;  // reserved bits must be zero
    m.kind = to_server ? K::kUploadSegmentRequest : K::kDownloadSegmentAck;
    m.toggle = (b0 & 0x10) != 0;
    return Parse::kOk;
  }
  m.index = static_cast<std::uint16_t>(read_le(f.data, 1, 2));
  m.subindex = f.data[3];
  m.value = read_le(f.data, 4, 4);
  m.size = 0;
  const bool expedited = (b0 & 0x02) != 0;
  const bool size_given = (b0 & 0x01) != 0;
  const std::uint8_t n = (b0 >> 2) & 0x03;
  if (cs == 4) {
    m.kind = K::kAbort;
    return Parse::kOk;
  }
  if (to_server) {
    if (cs == 1) {
      if (!expedited) {
        if ((b0 & 0x0C) != 0) return Parse::kBadValue;  // n only with e = 1
        m.kind = K::kInitiateDownloadSegmented;
        m.size_known = size_given;
        if (!size_given) m.value = 0;
        return Parse::kOk;
      }
      m.kind = K::kDownloadRequest;
      m.size = size_given ? static_cast<std::uint8_t>(4 - n) : 0;
      if (m.size != 0 && m.size < 4) m.value &= (1U << (8 * m.size)) - 1U;
      return Parse::kOk;
    }
    if (cs == 2) {
      if ((b0 & 0x1F) != 0) return Parse::kBadValue;  // reserved bits must be zero
      m.kind = K::kUploadRequest;
      m.value = 0;
      return Parse::kOk;
    }
    return cs == 5 || cs == 6 ? parse_sdo_block(f, true, cs, m) : Parse::kBadValue;
  }
  if (cs == 3) {
    if ((b0 & 0x1F) != 0) return Parse::kBadValue;
    m.kind = K::kDownloadAck;
    m.value = 0;
    return Parse::kOk;
  }
  if (cs == 2) {
    if (!expedited) {
      if ((b0 & 0x0C) != 0) return Parse::kBadValue;
      m.kind = K::kInitiateUploadSegmented;
      m.size_known = size_given;
      if (!size_given) m.value = 0;
      return Parse::kOk;
    }
    m.kind = K::kUploadResponse;
    m.size = size_given ? static_cast<std::uint8_t>(4 - n) : 0;
    if (m.size != 0 && m.size < 4) m.value &= (1U << (8 * m.size)) - 1U;
    return Parse::kOk;
  }
  return cs == 5 || cs == 6 ? parse_sdo_block(f, false, cs, m) : Parse::kBadValue;
}

const char* to_string(SdoClient::Status s) noexcept {
  switch (s) {
    case SdoClient::Status::kIdle: return "idle";
    case SdoClient::Status::kBusy: return "busy";
    case SdoClient::Status::kDone: return "done";
    case SdoClient::Status::kAborted: return "aborted";
    case SdoClient::Status::kTimeout: return "timeout";
    case SdoClient::Status::kProtocolError: return "protocol error";
    case SdoClient::Status::kSendFailed: return "send failed";
  }
  return "?";
}

void SdoClient::abort(std::uint32_t code, Status s) noexcept {
  abort_code_ = code;
  (void)transport_->send(make_sdo(node_, {SdoMessage::Kind::kAbort, index_, sub_, 0, abort_code_}, true));
  status_ = s;
}

bool SdoClient::begin(bool upload, std::uint16_t index, std::uint8_t sub) noexcept {
  if (status_ == Status::kBusy || transport_ == nullptr) return false;
  upload_ = upload;
  segmented_ = false;
  block_ = Block::kNone;
  segments_ = 0;
  sub_blocks_ = 0;
  repeated_ = 0;
  crc_used_ = false;
  last_seen_ = false;
  index_ = index;
  sub_ = sub;
  size_ = 0;
  value_ = 0;
  len_ = 0;
  sent_ = 0;
  toggle_ = false;
  abort_code_ = 0;
  progress_ = false;
  return true;
}

SdoClient::Status SdoClient::start_download(std::uint16_t index, std::uint8_t sub,
                                            std::uint32_t value, std::uint8_t size,
                                            std::int64_t now_ns) noexcept {
  if (!begin(false, index, sub)) return Status::kBusy;
  size_ = size;
  value_ = value;
  const CanFrame f = make_sdo(node_, {SdoMessage::Kind::kDownloadRequest, index, sub, size, value});
  if (transport_->send(f) != CanStatus::kOk) return status_ = Status::kSendFailed;
  deadline_ns_ = now_ns + timeout_ns_;
  return status_ = Status::kBusy;
}

SdoClient::Status SdoClient::start_download_data(std::uint16_t index, std::uint8_t sub,
                                                 std::span<const std::uint8_t> data, std::int64_t now_ns) noexcept {
  if (status_ == Status::kBusy || transport_ == nullptr) return Status::kBusy;
  if (data.size() <= 4) {
    return start_download(index, sub, read_le(data, 0, data.size()), static_cast<std::uint8_t>(data.size()), now_ns);
  }
  if (data.size() > kMaxData) return status_ = Status::kProtocolError;
  (void)begin(false, index, sub);
  segmented_ = true;
  std::memcpy(buf_.data(), data.data(), data.size());
  len_ = data.size();
  SdoMessage m{SdoMessage::Kind::kInitiateDownloadSegmented, index, sub, 0, static_cast<std::uint32_t>(data.size())};
  if (transport_->send(make_sdo(node_, m)) != CanStatus::kOk) return status_ = Status::kSendFailed;
  deadline_ns_ = now_ns + timeout_ns_;
  return status_ = Status::kBusy;
}

SdoClient::Status SdoClient::start_upload(std::uint16_t index, std::uint8_t sub,
                                          std::int64_t now_ns) noexcept {
  if (!begin(true, index, sub)) return Status::kBusy;
  const CanFrame f = make_sdo(node_, {SdoMessage::Kind::kUploadRequest, index, sub, 0, 0});
  if (transport_->send(f) != CanStatus::kOk) return status_ = Status::kSendFailed;
  deadline_ns_ = now_ns + timeout_ns_;
  return status_ = Status::kBusy;
}

SdoClient::Status SdoClient::start_block_upload(std::uint16_t index, std::uint8_t sub, std::int64_t now_ns,
                                                std::uint8_t blksize) noexcept {
  if (blksize < 1 || blksize > kSdoMaxBlockSize) return status_ == Status::kBusy ? Status::kBusy : (status_ = Status::kProtocolError);
  if (!begin(true, index, sub)) return Status::kBusy;
  block_ = Block::kInitiate;
  blksize_ = blksize;
  SdoMessage m{SdoMessage::Kind::kBlockUploadInitiate, index, sub, 0, 0};
  m.crc = true;
  m.blksize = blksize;
  m.pst = 0;
  if (transport_->send(make_sdo(node_, m)) != CanStatus::kOk) return status_ = Status::kSendFailed;
  deadline_ns_ = now_ns + timeout_ns_;
  return status_ = Status::kBusy;
}

SdoClient::Status SdoClient::start_block_download(std::uint16_t index, std::uint8_t sub,
                                                  std::span<const std::uint8_t> data, std::int64_t now_ns) noexcept {
  if (status_ == Status::kBusy || transport_ == nullptr) return Status::kBusy;
  if (data.empty() || data.size() > kMaxData) return status_ = Status::kProtocolError;
  (void)begin(false, index, sub);
  block_ = Block::kInitiate;
  std::memcpy(buf_.data(), data.data(), data.size());
  len_ = data.size();
  SdoMessage m{SdoMessage::Kind::kBlockDownloadInitiate, index, sub, 0, static_cast<std::uint32_t>(data.size())};
  m.crc = true;
  m.size_known = true;
  if (transport_->send(make_sdo(node_, m)) != CanStatus::kOk) return status_ = Status::kSendFailed;
  deadline_ns_ = now_ns + timeout_ns_;
  return status_ = Status::kBusy;
}

bool SdoClient::send_next_segment() noexcept {
  SdoMessage m;
  m.kind = SdoMessage::Kind::kDownloadSegment;
  m.toggle = toggle_;
  const std::size_t left = len_ - sent_;
  m.segment_len = static_cast<std::uint8_t>(left > 7 ? 7 : left);
  std::memcpy(m.segment.data(), buf_.data() + sent_, m.segment_len);
  m.last = left <= 7;
  sent_ += m.segment_len;
  ++segments_;
  return transport_->send(make_sdo(node_, m)) == CanStatus::kOk;
}

bool SdoClient::request_upload_segment() noexcept {
  SdoMessage r;
  r.kind = SdoMessage::Kind::kUploadSegmentRequest;
  r.toggle = toggle_;
  return transport_->send(make_sdo(node_, r)) == CanStatus::kOk;
}

// Block download: the segments of one sub-block, from block_start_ (seqno 1..).
bool SdoClient::send_sub_block() noexcept {
  ++sub_blocks_;
  std::size_t pos = block_start_;
  for (std::uint8_t seq = 1; seq <= blksize_ && pos < len_; ++seq) {
    SdoMessage m;
    m.kind = SdoMessage::Kind::kBlockDownloadSegment;
    m.seqno = seq;
    const std::size_t n = len_ - pos > 7 ? 7 : len_ - pos;
    std::memcpy(m.segment.data(), buf_.data() + pos, n);
    pos += n;
    m.last = pos >= len_;
    ++segments_;
    if (transport_->send(make_sdo(node_, m)) != CanStatus::kOk) return false;
  }
  sent_ = pos;
  return true;
}

// Frames of a block transfer (block_ != kNone). True = consumed.
bool SdoClient::on_block_frame(const CanFrame& f) noexcept {
  using K = SdoMessage::Kind;
  SdoMessage m;
  const bool sub_block_in = upload_ && block_ == Block::kSubBlock;
  const Parse p = sub_block_in ? parse_sdo_block_segment(f, node_, false, m) : parse_sdo(f, node_, false, m);
  if (p != Parse::kOk) {
    abort(sub_block_in && p == Parse::kBadValue ? sdo_abort::kInvalidSequence : sdo_abort::kBadCommand,
          Status::kProtocolError);
    return true;
  }
  const bool has_mux = m.kind == K::kAbort || m.kind == K::kBlockUploadResponse || m.kind == K::kBlockDownloadResponse ||
                       m.kind == K::kUploadResponse || m.kind == K::kInitiateUploadSegmented;
  if (has_mux && (m.index != index_ || m.subindex != sub_)) return true;  // stale reply to an earlier request
  progress_ = true;
  if (m.kind == K::kAbort) {
    abort_code_ = m.value;
    status_ = Status::kAborted;
    return true;
  }
  if (upload_) {
    if (block_ == Block::kInitiate && m.kind == K::kBlockUploadResponse) {
      if (m.size_known && m.value > kMaxData) {
        abort(sdo_abort::kOutOfMemory, Status::kAborted);
        return true;
      }
      crc_used_ = m.crc;
      block_ = Block::kSubBlock;
      ackseq_ = 0;
      value_ = m.size_known ? m.value : 0;  // expected size until the end
      size_ = m.size_known ? 1 : 0;
      SdoMessage r{K::kBlockUploadStart, index_, sub_, 0, 0};
      if (transport_->send(make_sdo(node_, r, true)) != CanStatus::kOk) status_ = Status::kSendFailed;
      return true;
    }
    if (block_ == Block::kInitiate && (m.kind == K::kUploadResponse || m.kind == K::kInitiateUploadSegmented)) {
      block_ = Block::kNone;  // the server chose an expedited/segmented transfer (CiA 301 allows it)
      progress_ = false;
      return on_frame(f);
    }
    if (block_ == Block::kSubBlock && m.kind == K::kBlockUploadSegment) {
      if (m.seqno == ackseq_ + 1 && !last_seen_) {
        if (len_ + 7 > buf_.size()) {
          abort(sdo_abort::kOutOfMemory, Status::kAborted);
          return true;
        }
        std::memcpy(buf_.data() + len_, m.segment.data(), 7);
        len_ += 7;
        ++ackseq_;
        ++segments_;
        last_seen_ = m.last;
      } else {
        ++repeated_;  // out of sequence after a loss: discarded, the server repeats it
      }
      if (m.last || m.seqno == blksize_) {
        ++sub_blocks_;
        SdoMessage r{K::kBlockUploadAck, index_, sub_, 0, 0};
        r.seqno = ackseq_;
        r.blksize = blksize_;
        ackseq_ = 0;
        if (last_seen_) block_ = Block::kEnd;
        if (transport_->send(make_sdo(node_, r, true)) != CanStatus::kOk) status_ = Status::kSendFailed;
      }
      return true;
    }
    if (block_ == Block::kEnd && m.kind == K::kBlockUploadEnd) {
      if (m.unused > len_ || len_ - m.unused > kMaxData) {
        abort(sdo_abort::kBadCommand, Status::kProtocolError);
        return true;
      }
      len_ -= m.unused;
      if (size_ != 0 && value_ != len_) {
        abort(sdo_abort::kLengthMismatch, Status::kProtocolError);
        return true;
      }
      if (crc_used_ && sdo_block_crc({buf_.data(), len_}) != m.crc16) {
        abort(sdo_abort::kCrcError, Status::kProtocolError);
        return true;
      }
      value_ = read_le(buf_, 0, len_ < 4 ? len_ : 4);
      size_ = static_cast<std::uint8_t>(len_ < 4 ? len_ : 4);
      SdoMessage r{K::kBlockUploadEndResponse, index_, sub_, 0, 0};
      status_ = transport_->send(make_sdo(node_, r, true)) == CanStatus::kOk ? Status::kDone : Status::kSendFailed;
      return true;
    }
  } else {
    if (block_ == Block::kInitiate && m.kind == K::kBlockDownloadResponse) {
      crc_used_ = m.crc;
      blksize_ = m.blksize;
      block_start_ = 0;
      block_ = Block::kSubBlock;
      if (!send_sub_block()) status_ = Status::kSendFailed;
      return true;
    }
    if (block_ == Block::kSubBlock && m.kind == K::kBlockDownloadAck) {
      const std::size_t in_block = (sent_ - block_start_ + 6) / 7;
      if (m.seqno > in_block) {
        abort(sdo_abort::kInvalidSequence, Status::kProtocolError);
        return true;
      }
      repeated_ += static_cast<std::uint32_t>(in_block - m.seqno);
      const std::size_t acked = block_start_ + 7U * m.seqno;
      block_start_ = acked < len_ ? acked : len_;
      blksize_ = m.blksize;
      if (block_start_ < len_) {
        if (!send_sub_block()) status_ = Status::kSendFailed;
        return true;
      }
      block_ = Block::kEnd;
      SdoMessage r{K::kBlockDownloadEnd, index_, sub_, 0, 0};
      r.unused = static_cast<std::uint8_t>((7 - len_ % 7) % 7);
      r.crc16 = crc_used_ ? sdo_block_crc({buf_.data(), len_}) : 0;
      if (transport_->send(make_sdo(node_, r)) != CanStatus::kOk) status_ = Status::kSendFailed;
      return true;
    }
    if (block_ == Block::kEnd && m.kind == K::kBlockDownloadEndResponse) {
      status_ = Status::kDone;
      return true;
    }
  }
  abort(sdo_abort::kBadCommand, Status::kProtocolError);
  return true;
}

bool SdoClient::on_frame(const CanFrame& f) noexcept {
  using K = SdoMessage::Kind;
  if (f.id != sdo_tx_cob_id(node_)) return false;
  if (status_ != Status::kBusy) return true;  // late reply to a finished transfer: ignore
  if (block_ != Block::kNone) return on_block_frame(f);
  SdoMessage m;
  const Parse p = parse_sdo(f, node_, false, m);
  if (p != Parse::kOk) {
    abort(sdo_abort::kBadCommand, Status::kProtocolError);
    return true;
  }
  const bool has_mux = m.kind != K::kUploadSegment && m.kind != K::kDownloadSegmentAck;
  if (has_mux && (m.index != index_ || m.subindex != sub_)) return true;  // stale reply to an earlier request
  progress_ = true;  // poll() re-arms the timeout: it bounds each request/segment, not the transfer
  switch (m.kind) {
    case K::kAbort:
      abort_code_ = m.value;
      status_ = Status::kAborted;
      return true;
    case K::kDownloadAck:
      if (upload_) {
        abort(sdo_abort::kBadCommand, Status::kProtocolError);
      } else if (!segmented_) {
        status_ = Status::kDone;
      } else if (!send_next_segment()) {
        status_ = Status::kSendFailed;
      }
      return true;
    case K::kDownloadSegmentAck:
      if (upload_ || !segmented_ || sent_ == 0) {
        abort(sdo_abort::kBadCommand, Status::kProtocolError);
      } else if (m.toggle != toggle_) {
        abort(sdo_abort::kToggleBit, Status::kProtocolError);
      } else if (sent_ >= len_) {
        status_ = Status::kDone;
      } else {
        toggle_ = !toggle_;
        if (!send_next_segment()) status_ = Status::kSendFailed;
      }
      return true;
    case K::kUploadResponse:
      if (!upload_ || segmented_) {
        abort(sdo_abort::kBadCommand, Status::kProtocolError);
      } else {
        value_ = m.value;
        size_ = m.size;
        len_ = m.size == 0 ? 4 : m.size;
        write_le(buf_, 0, len_, value_);
        status_ = Status::kDone;
      }
      return true;
    case K::kInitiateUploadSegmented:
      if (!upload_ || segmented_) {
        abort(sdo_abort::kBadCommand, Status::kProtocolError);
      } else if (m.size_known && m.value > kMaxData) {
        abort(sdo_abort::kOutOfMemory, Status::kAborted);
      } else {
        segmented_ = true;
        toggle_ = false;
        len_ = 0;
        if (!request_upload_segment()) status_ = Status::kSendFailed;
      }
      return true;
    case K::kUploadSegment:
      if (!upload_ || !segmented_) {
        abort(sdo_abort::kBadCommand, Status::kProtocolError);
      } else if (m.toggle != toggle_) {
        abort(sdo_abort::kToggleBit, Status::kProtocolError);
      } else if (len_ + m.segment_len > kMaxData) {
        abort(sdo_abort::kOutOfMemory, Status::kAborted);
      } else {
        std::memcpy(buf_.data() + len_, m.segment.data(), m.segment_len);
        len_ += m.segment_len;
        ++segments_;
        if (m.last) {
          value_ = read_le(buf_, 0, len_ < 4 ? len_ : 4);
          size_ = static_cast<std::uint8_t>(len_ < 4 ? len_ : 4);
          status_ = Status::kDone;
        } else {
          toggle_ = !toggle_;
          if (!request_upload_segment()) status_ = Status::kSendFailed;
        }
      }
      return true;
    default:
      abort(sdo_abort::kBadCommand, Status::kProtocolError);
      return true;
  }
}

SdoClient::Status SdoClient::poll(std::int64_t now_ns) noexcept {
  if (status_ == Status::kBusy && progress_) deadline_ns_ = now_ns + timeout_ns_;
  progress_ = false;
  if (status_ == Status::kBusy && now_ns >= deadline_ns_) abort(sdo_abort::kTimeout, Status::kTimeout);
  return status_;
}

int PdoMapping::offset_of(std::uint16_t index, std::uint8_t sub) const noexcept {
  int offset = 0;
  for (std::uint8_t i = 0; i < count; ++i) {
    if (entries[i].index == index && entries[i].subindex == sub) return offset;
    offset += entries[i].bits / 8;
  }
  return -1;
}

}  // namespace comand::hal::canopen
