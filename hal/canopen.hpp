#pragma once
// CANopen (CiA 301) subset: COB-IDs of the predefined connection set, NMT, SYNC, heartbeat, EMCY,
// SDO expedited, segmented and block (codec and client state machine), PDO mapping entries and little-endian packing.
// Every encoder/decoder is noexcept, allocation-free and validates length, id and command bytes.

#include <array>
#include <cstdint>
#include <span>

#include "hal/can_frame.hpp"
#include "hal/can_transport.hpp"

namespace comand::hal::canopen {

// Predefined connection set (CiA 301 §7.3.3).
inline constexpr std::uint32_t kNmtCobId = 0x000;
inline constexpr std::uint32_t kSyncCobId = 0x080;
[[nodiscard]] constexpr std::uint32_t emcy_cob_id(std::uint8_t node) noexcept { return 0x080U + node; }
[[nodiscard]] constexpr std::uint32_t tpdo_cob_id(int pdo, std::uint8_t node) noexcept {
  return 0x180U + 0x100U * static_cast<std::uint32_t>(pdo - 1) + node;  // pdo 1..4
}
[[nodiscard]] constexpr std::uint32_t rpdo_cob_id(int pdo, std::uint8_t node) noexcept {
  return 0x200U + 0x100U * static_cast<std::uint32_t>(pdo - 1) + node;
}
[[nodiscard]] constexpr std::uint32_t sdo_tx_cob_id(std::uint8_t node) noexcept { return 0x580U + node; }  // server -> client
[[nodiscard]] constexpr std::uint32_t sdo_rx_cob_id(std::uint8_t node) noexcept { return 0x600U + node; }  // client -> server
[[nodiscard]] constexpr std::uint32_t heartbeat_cob_id(std::uint8_t node) noexcept { return 0x700U + node; }
[[nodiscard]] constexpr bool is_valid_node_id(int node) noexcept { return node >= 1 && node <= 127; }

enum class Parse : std::uint8_t { kOk, kWrongId, kBadLength, kBadValue, kUnsupported };
[[nodiscard]] const char* to_string(Parse p) noexcept;

// ---- little-endian helpers
[[nodiscard]] std::uint32_t read_le(std::span<const std::uint8_t> bytes, std::size_t offset,
                                    std::size_t size) noexcept;
void write_le(std::span<std::uint8_t> bytes, std::size_t offset, std::size_t size,
              std::uint32_t value) noexcept;

// ---- NMT
enum class NmtCommand : std::uint8_t {
  kStart = 0x01,
  kStop = 0x02,
  kEnterPreOperational = 0x80,
  kResetNode = 0x81,
  kResetCommunication = 0x82,
};
enum class NmtState : std::uint8_t {
  kBootUp = 0x00,
  kStopped = 0x04,
  kOperational = 0x05,
  kPreOperational = 0x7F,
};
[[nodiscard]] const char* to_string(NmtState s) noexcept;
[[nodiscard]] CanFrame make_nmt(NmtCommand cmd, std::uint8_t node) noexcept;  // node 0 = all
[[nodiscard]] Parse parse_nmt(const CanFrame& f, NmtCommand& cmd, std::uint8_t& node) noexcept;

// ---- SYNC (counter 0 = no counter byte, else 1..240)
[[nodiscard]] CanFrame make_sync(std::uint8_t counter) noexcept;
[[nodiscard]] Parse parse_sync(const CanFrame& f, std::uint8_t& counter) noexcept;

// ---- Heartbeat / boot-up
[[nodiscard]] CanFrame make_heartbeat(std::uint8_t node, NmtState state) noexcept;
[[nodiscard]] Parse parse_heartbeat(const CanFrame& f, std::uint8_t& node, NmtState& state) noexcept;

// ---- EMCY
struct Emcy {
  std::uint16_t error_code = 0;     // CiA 301 table 21 / CiA 402 codes; 0x0000 = error reset
  std::uint8_t error_register = 0;  // object 0x1001
  std::array<std::uint8_t, 5> vendor{};
};
[[nodiscard]] CanFrame make_emcy(std::uint8_t node, const Emcy& e) noexcept;
[[nodiscard]] Parse parse_emcy(const CanFrame& f, std::uint8_t& node, Emcy& e) noexcept;
// Static text for an error code (most specific known class), never null.
[[nodiscard]] const char* emcy_code_text(std::uint16_t code) noexcept;
// "0x8250 RPDO timeout [register: generic, communication]" into out (NUL-terminated, truncated to
// fit); returns the characters written. Real-time safe.
std::size_t format_emcy(const Emcy& e, std::span<char> out) noexcept;

// ---- SDO: expedited (at most 4 data bytes) and segmented (up to SdoClient::kMaxData bytes)
namespace sdo_abort {
inline constexpr std::uint32_t kToggleBit = 0x05030000;
inline constexpr std::uint32_t kTimeout = 0x05040000;
inline constexpr std::uint32_t kInvalidBlockSize = 0x05040002;
inline constexpr std::uint32_t kInvalidSequence = 0x05040003;
inline constexpr std::uint32_t kCrcError = 0x05040004;
inline constexpr std::uint32_t kOutOfMemory = 0x05040005;
inline constexpr std::uint32_t kBadCommand = 0x05040001;
inline constexpr std::uint32_t kUnsupportedAccess = 0x06010000;
inline constexpr std::uint32_t kWriteOnly = 0x06010001;
inline constexpr std::uint32_t kReadOnly = 0x06010002;
inline constexpr std::uint32_t kNoObject = 0x06020000;
inline constexpr std::uint32_t kCannotMap = 0x06040041;
inline constexpr std::uint32_t kPdoTooLong = 0x06040042;
inline constexpr std::uint32_t kLengthMismatch = 0x06070010;
inline constexpr std::uint32_t kNoSubindex = 0x06090011;
inline constexpr std::uint32_t kValueRange = 0x06090030;
inline constexpr std::uint32_t kGeneral = 0x08000000;
inline constexpr std::uint32_t kDeviceState = 0x08000022;
}  // namespace sdo_abort
[[nodiscard]] const char* sdo_abort_text(std::uint32_t code) noexcept;

struct SdoMessage {
  enum class Kind : std::uint8_t {
    kDownloadRequest,   // client -> server, expedited write
    kDownloadAck,       // server -> client
    kUploadRequest,     // client -> server
    kUploadResponse,    // server -> client, expedited
    kAbort,             // either direction
    kInitiateDownloadSegmented,  // client -> server; value = total size (size_known)
    kInitiateUploadSegmented,    // server -> client; value = total size (size_known)
    kDownloadSegment,   // client -> server: toggle, last, segment[0..segment_len)
    kDownloadSegmentAck,  // server -> client: toggle
    kUploadSegmentRequest,  // client -> server: toggle
    kUploadSegment,     // server -> client: toggle, last, segment[0..segment_len)
    // Block transfer (CiA 301 §7.2.4.3.9-16). Sub-block segments carry no command specifier
    // (byte 0 = c | seqno): parse them with parse_sdo_block_segment() while a sub-block is due.
    kBlockDownloadInitiate,   // client -> server: crc, size_known, value = size
    kBlockDownloadResponse,   // server -> client: crc, blksize
    kBlockDownloadSegment,    // client -> server: seqno, last, segment[0..7)
    kBlockDownloadAck,        // server -> client: ackseq, blksize (of the next sub-block)
    kBlockDownloadEnd,        // client -> server: unused (bytes of the last segment), crc16
    kBlockDownloadEndResponse,  // server -> client
    kBlockUploadInitiate,     // client -> server: crc, blksize, pst (protocol switch threshold)
    kBlockUploadResponse,     // server -> client: crc, size_known, value = size
    kBlockUploadStart,        // client -> server
    kBlockUploadSegment,      // server -> client: seqno, last, segment[0..7)
    kBlockUploadAck,          // client -> server: ackseq, blksize
    kBlockUploadEnd,          // server -> client: unused, crc16
    kBlockUploadEndResponse,  // client -> server
  };
  Kind kind = Kind::kAbort;
  std::uint16_t index = 0;
  std::uint8_t subindex = 0;
  std::uint8_t size = 0;      // data bytes for expedited transfers (1..4), 0 if unspecified
  std::uint32_t value = 0;    // data, or the abort code, or the segmented transfer's size
  bool size_known = true;     // initiate segmented: the size field is valid (bit s)
  bool toggle = false;        // segments and their acks
  bool last = false;          // segment: no more segments follow (bit c)
  std::uint8_t segment_len = 0;
  std::array<std::uint8_t, 7> segment{};
  // Block transfer fields.
  bool crc = false;            // initiate: the sender supports CRC (cc / sc)
  std::uint8_t seqno = 0;      // block segment: 1..127; block ack: ackseq (0..127)
  std::uint8_t blksize = 0;    // 1..127 segments per sub-block
  std::uint8_t pst = 0;        // block upload initiate: 0 = no switch to segmented
  std::uint8_t unused = 0;     // block end: bytes of the last segment without data (0..6)
  std::uint16_t crc16 = 0;     // block end: CRC-16-CCITT of the data (0 if not used)
  [[nodiscard]] bool to_server() const noexcept {
    switch (kind) {
      case Kind::kDownloadRequest: case Kind::kUploadRequest: case Kind::kInitiateDownloadSegmented:
      case Kind::kDownloadSegment: case Kind::kUploadSegmentRequest: case Kind::kBlockDownloadInitiate:
      case Kind::kBlockDownloadSegment: case Kind::kBlockDownloadEnd: case Kind::kBlockUploadInitiate:
      case Kind::kBlockUploadStart: case Kind::kBlockUploadAck: case Kind::kBlockUploadEndResponse:
        return true;
      default:
        return false;
    }
  }
};
// CRC of an SDO block transfer: CRC-16-CCITT, polynomial x^16 + x^12 + x^5 + 1, initial 0.
[[nodiscard]] std::uint16_t sdo_block_crc(std::span<const std::uint8_t> data, std::uint16_t crc = 0) noexcept;
inline constexpr std::uint8_t kSdoMaxBlockSize = 127;
// Encode a message on the COB-ID for its direction (requests to 0x600+node, replies to 0x580+node;
// an abort goes to the server if abort_to_server, else to the client).
[[nodiscard]] CanFrame make_sdo(std::uint8_t node, const SdoMessage& m,
                                bool abort_to_server = false) noexcept;
// Decode. to_server selects which COB-ID is expected (0x600+node if true). Sub-block segments of a
// block transfer cannot be told from other frames by their content: use parse_sdo_block_segment
// for the frames of a sub-block in progress.
[[nodiscard]] Parse parse_sdo(const CanFrame& f, std::uint8_t node, bool to_server,
                              SdoMessage& m) noexcept;
// A sub-block segment (kBlockDownloadSegment to the server, kBlockUploadSegment to the client);
// seqno 0 is kBadValue. An abort (0x80 with a non-zero code in bytes 4..7) still parses as kAbort.
[[nodiscard]] Parse parse_sdo_block_segment(const CanFrame& f, std::uint8_t node, bool to_server,
                                            SdoMessage& m) noexcept;

// SDO client for one server node: expedited, and segmented when the data does not fit 4 bytes
// (upload: the server decides; download: start_download_data with more than 4 bytes), and block
// transfer (start_block_upload / start_block_download: sub-blocks of up to 127 segments, lost
// segments repeated from the server's/client's acknowledged sequence number, CRC checked when both
// sides support it; a server that answers a block upload with a plain upload response is followed).
// Drive it with on_frame() for every received frame and poll() each cycle; a missing reply after
// timeout_ns (per request/segment/sub-block) aborts with 0x05040000, a toggle error with
// 0x05030000, a CRC mismatch with 0x05040004. Real-time safe.
class SdoClient {
 public:
  static constexpr std::size_t kMaxData = 256;  // bytes of one segmented transfer
  enum class Status : std::uint8_t { kIdle, kBusy, kDone, kAborted, kTimeout, kProtocolError, kSendFailed };

  SdoClient() = default;
  SdoClient(CanTransport& transport, std::uint8_t node, std::int64_t timeout_ns) noexcept
      : transport_(&transport), node_(node), timeout_ns_(timeout_ns) {}

  [[nodiscard]] Status start_download(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                                      std::uint8_t size, std::int64_t now_ns) noexcept;
  [[nodiscard]] Status start_upload(std::uint16_t index, std::uint8_t sub, std::int64_t now_ns) noexcept;
  // Download of any length up to kMaxData (expedited up to 4 bytes, segmented above).
  [[nodiscard]] Status start_download_data(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data,
                                           std::int64_t now_ns) noexcept;
  // Block transfers; blksize = segments per sub-block the client accepts (upload, 1..127).
  [[nodiscard]] Status start_block_upload(std::uint16_t index, std::uint8_t sub, std::int64_t now_ns,
                                          std::uint8_t blksize = kSdoMaxBlockSize) noexcept;
  [[nodiscard]] Status start_block_download(std::uint16_t index, std::uint8_t sub,
                                            std::span<const std::uint8_t> data, std::int64_t now_ns) noexcept;
  // True if the frame was this server's SDO reply (consumed).
  bool on_frame(const CanFrame& f) noexcept;
  Status poll(std::int64_t now_ns) noexcept;

  [[nodiscard]] Status status() const noexcept { return status_; }
  [[nodiscard]] std::uint32_t value() const noexcept { return value_; }        // upload result
  [[nodiscard]] std::uint8_t value_size() const noexcept { return size_; }     // bytes, 0 = unspecified
  // Upload result as bytes (expedited: the value's bytes; segmented: everything received, at most
  // kMaxData; a longer object aborts with 0x05040005 out of memory).
  [[nodiscard]] std::span<const std::uint8_t> data() const noexcept { return {buf_.data(), len_}; }
  [[nodiscard]] std::uint32_t segments() const noexcept { return segments_; }  // of the last transfer
  // Block transfers: sub-blocks of the last transfer and segments sent/received again after a
  // loss (block download: repeated by this client; block upload: discarded out of sequence).
  [[nodiscard]] std::uint32_t sub_blocks() const noexcept { return sub_blocks_; }
  [[nodiscard]] std::uint32_t repeated_segments() const noexcept { return repeated_; }
  [[nodiscard]] bool crc_used() const noexcept { return crc_used_; }
  [[nodiscard]] std::uint32_t abort_code() const noexcept { return abort_code_; }
  [[nodiscard]] std::uint8_t node() const noexcept { return node_; }

 private:
  CanTransport* transport_ = nullptr;
  std::uint8_t node_ = 0;
  std::int64_t timeout_ns_ = 0;
  std::int64_t deadline_ns_ = 0;
  bool upload_ = false;
  std::uint16_t index_ = 0;
  std::uint8_t sub_ = 0;
  std::uint8_t size_ = 0;
  std::uint32_t value_ = 0;
  std::uint32_t abort_code_ = 0;
  Status status_ = Status::kIdle;
  bool segmented_ = false;
  bool toggle_ = false;
  bool progress_ = false;
  std::size_t len_ = 0;    // upload: bytes received; download: bytes to send
  std::size_t sent_ = 0;   // download: bytes sent
  std::uint32_t segments_ = 0;
  std::array<std::uint8_t, kMaxData + 7> buf_{};  // + the padding of a last block segment
  // Block transfer state.
  enum class Block : std::uint8_t { kNone, kInitiate, kSubBlock, kEnd } block_ = Block::kNone;
  std::uint8_t blksize_ = 0;      // current sub-block size
  std::uint8_t ackseq_ = 0;       // upload: last segment received in sequence
  std::size_t block_start_ = 0;   // download: offset of the current sub-block
  bool crc_used_ = false;
  bool last_seen_ = false;        // upload: the segment with c = 1 was received
  std::uint32_t sub_blocks_ = 0;
  std::uint32_t repeated_ = 0;
  bool begin(bool upload, std::uint16_t index, std::uint8_t sub) noexcept;
  bool send_next_segment() noexcept;
  bool request_upload_segment() noexcept;
  bool send_sub_block() noexcept;
  bool on_block_frame(const CanFrame& f) noexcept;
  void abort(std::uint32_t code, Status s) noexcept;
};
[[nodiscard]] const char* to_string(SdoClient::Status s) noexcept;

// ---- PDO mapping (objects 0x1600.. / 0x1A00..)
struct PdoEntry {
  std::uint16_t index = 0;
  std::uint8_t subindex = 0;
  std::uint8_t bits = 0;  // 8, 16 or 32 (byte aligned)
  [[nodiscard]] constexpr std::uint32_t encode() const noexcept {
    return (static_cast<std::uint32_t>(index) << 16) | (static_cast<std::uint32_t>(subindex) << 8) | bits;
  }
  [[nodiscard]] static constexpr PdoEntry decode(std::uint32_t v) noexcept {
    return PdoEntry{static_cast<std::uint16_t>(v >> 16), static_cast<std::uint8_t>(v >> 8),
                    static_cast<std::uint8_t>(v)};
  }
  friend constexpr bool operator==(const PdoEntry&, const PdoEntry&) = default;
};

inline constexpr std::size_t kMaxPdoEntries = 10;  // the 20-byte IMU TPDO maps 10 objects
struct PdoMapping {
  std::array<PdoEntry, kMaxPdoEntries> entries{};
  std::uint8_t count = 0;
  // Payload bytes the mapping occupies.
  [[nodiscard]] constexpr std::uint8_t byte_size() const noexcept {
    unsigned bits = 0;
    for (std::uint8_t i = 0; i < count; ++i) bits += entries[i].bits;
    return static_cast<std::uint8_t>(bits / 8);
  }
  // Byte offset of an object in the payload, or -1 if it is not mapped.
  [[nodiscard]] int offset_of(std::uint16_t index, std::uint8_t sub = 0) const noexcept;
  friend constexpr bool operator==(const PdoMapping&, const PdoMapping&) = default;
};

// Communication parameter (0x1400.. / 0x1800..), the subindices used here.
struct PdoComm {
  std::uint32_t cob_id = 0;                 // bit 31 = PDO not valid
  std::uint8_t transmission_type = 1;       // 1..240 = every n-th SYNC
  std::uint16_t event_timer_ms = 0;         // RPDO: deadline monitoring; TPDO: event timer
  std::uint8_t sync_start = 0;              // TPDO: SYNC counter value of the first transmission
};
inline constexpr std::uint32_t kPdoInvalid = 0x80000000U;

}  // namespace comand::hal::canopen
