#include "sim/drives/emulated_node.hpp"

#include <algorithm>
#include <cmath>

#include "hal/protocol.hpp"

namespace comand::sim {

using hal::CanFrame;
namespace co = hal::canopen;
namespace ab = hal::canopen::sdo_abort;
namespace pr = hal::protocol;

EmulatedNode::EmulatedNode(hal::CanTransport& bus, std::uint8_t node_id,
                           std::shared_ptr<const hal::eds::DeviceDescription> od)
    : bus_(bus),
      id_(node_id),
      od_(std::move(od)),
      device_type_(static_cast<std::uint32_t>(od_->value(pr::kDeviceType, 0).value_or(0))) {
  for (const auto& [index, o] : od_->objects) {
    for (const auto& [sub, e] : o.subs) {
      Stored st;
      st.index = index;
      st.sub = sub;
      st.access = e.access;
      if (!e.is_string()) {
        const unsigned bits = e.bits();
        if (bits == 0 || bits > 32) continue;  // 64-bit and domain objects: not emulated
        st.size = static_cast<std::uint8_t>((bits + 7) / 8);
      }
      stored_.push_back(st);
    }
  }
  auto highest = [this](std::uint16_t index) -> std::uint8_t {
    const hal::eds::Object* o = od_->object(index);
    if (o == nullptr || o->subs.empty()) return 0;
    return std::min<std::uint8_t>(o->subs.rbegin()->first, static_cast<std::uint8_t>(co::kMaxPdoEntries));
  };
  for (int i = 0; i < kMaxTpdos; ++i) tpdo_max_entries_[static_cast<std::size_t>(i)] = highest(static_cast<std::uint16_t>(pr::kTpdoMap + i));
  rpdo_max_entries_ = highest(pr::kRpdoMap);
  for (Stored& st : stored_) {
    const hal::eds::Entry* e = od_->find(st.index, st.sub);
    if (st.size == 0) {
      const std::string& v = e->parameter_value.empty() ? e->default_value : e->parameter_value;
      st.str_len = static_cast<std::uint8_t>(std::min(v.size(), st.str.size()));
      std::copy_n(v.begin(), st.str_len, st.str.begin());
    } else {
      const auto v = od_->value(st.index, st.sub, id_);  // construction time
      st.value = static_cast<std::uint32_t>(v.value_or(0));
    }
  }
  stored_defaults_ = stored_;
  reset_communication();
}

// Same size as stored_: the copy reuses its storage (no allocation).
void EmulatedNode::reset_stored() noexcept { stored_ = stored_defaults_; }

std::uint32_t EmulatedNode::parameter(std::uint16_t index, std::uint8_t sub) noexcept {
  const Stored* st = stored(index, sub);
  return st != nullptr ? st->value : 0;
}

std::uint32_t EmulatedNode::parameter_value(std::uint16_t index, std::uint8_t sub) const noexcept {
  for (const Stored& st : stored_) {
    if (st.index == index && st.sub == sub) return st.value;
  }
  return 0;
}

bool EmulatedNode::set_parameter(std::uint16_t index, std::uint8_t sub, std::uint32_t value) noexcept {
  Stored* st = stored(index, sub);
  if (st == nullptr || st->size == 0) return false;
  st->value = st->size >= 4 ? value : value & ((1U << (8U * st->size)) - 1U);
  return true;
}

EmulatedNode::Stored* EmulatedNode::stored(std::uint16_t index, std::uint8_t sub) noexcept {
  for (Stored& st : stored_) {
    if (st.index == index && st.sub == sub) return &st;
  }
  return nullptr;
}

bool EmulatedNode::eds_mappable(const co::PdoEntry& m, bool tpdo) const noexcept {
  const hal::eds::Entry* e = od_->find(m.index, m.subindex);
  return e != nullptr && e->pdo_mapping && e->bits() == m.bits && (tpdo ? e->readable() : e->writable());
}

bool EmulatedNode::send(const CanFrame& f) noexcept {
  if (faults.silent || !powered_) return false;
  return bus_.send(f) == hal::CanStatus::kOk;
}

void EmulatedNode::send_emcy(std::uint16_t code, std::uint8_t reg) noexcept {
  co::Emcy e;
  e.error_code = code;
  e.error_register = reg;
  if (send(co::make_emcy(id_, e))) ++counters_.emcys_sent;
}

void EmulatedNode::reset_communication() noexcept {
  heartbeat_ms_ = 0;
  if (const Stored* hb = stored(pr::kProducerHeartbeat, 0)) heartbeat_ms_ = static_cast<std::uint16_t>(hb->value);
  seg_.active = false;
  sync_overflow_ = 0;
  for (int i = 0; i < kMaxTpdos; ++i) {
    // Every PDO starts invalid: the master must configure and enable it (docs/can-protocol.md).
    tpdo_comm_[static_cast<std::size_t>(i)] = {co::kPdoInvalid | co::tpdo_cob_id(i + 1, id_), 1, 0, 0};
    tpdo_map_[static_cast<std::size_t>(i)] = {};
    tpdo_sync_count_[static_cast<std::size_t>(i)] = 0;
  }
  rpdo_comm_ = {co::kPdoInvalid | co::rpdo_cob_id(1, id_), 1, 0, 0};
  rpdo_map_ = {};
  rpdo_pending_ = false;
  rpdo_monitoring_ = false;
  consumer_ = 0;
  consumer_seen_ = false;
}

void EmulatedNode::power_on(std::int64_t now_ns) noexcept {
  powered_ = true;
  reset_stored();
  on_reset_app();
  reset_communication();
  error_register_ = 0;
  nmt_ = co::NmtState::kPreOperational;
  next_heartbeat_ns_ = now_ns;
  ++counters_.boots;
  (void)send(co::make_heartbeat(id_, co::NmtState::kBootUp));
}

void EmulatedNode::on_frame(const CanFrame& f, std::int64_t now_ns) noexcept {
  if (faults.silent || !powered_) return;
  if (f.id == co::kNmtCobId) {
    co::NmtCommand cmd{};
    std::uint8_t target = 0;
    if (co::parse_nmt(f, cmd, target) != co::Parse::kOk) return;
    if (target != 0 && target != id_) return;
    switch (cmd) {
      case co::NmtCommand::kStart:
        if (nmt_ != co::NmtState::kOperational) {
          // Entering operational (again, e.g. after the master's deactivate): the RPDO deadline
          // and the master-heartbeat watch start anew with the first RPDO / heartbeat.
          rpdo_monitoring_ = false;
          consumer_seen_ = false;
        }
        nmt_ = co::NmtState::kOperational;
        break;
      case co::NmtCommand::kStop: nmt_ = co::NmtState::kStopped; break;
      case co::NmtCommand::kEnterPreOperational: nmt_ = co::NmtState::kPreOperational; break;
      case co::NmtCommand::kResetNode:
      case co::NmtCommand::kResetCommunication:
        if (cmd == co::NmtCommand::kResetNode) {
          reset_stored();
          on_reset_app();
        }
        reset_communication();
        nmt_ = co::NmtState::kPreOperational;
        ++counters_.boots;
        next_heartbeat_ns_ = now_ns;
        (void)send(co::make_heartbeat(id_, co::NmtState::kBootUp));
        break;
    }
    return;
  }
  if (f.id == co::sdo_rx_cob_id(id_)) {
    if (nmt_ != co::NmtState::kStopped) handle_sdo(f);
    return;
  }
  if (consumer_ != 0 && f.id == 0x700U + ((consumer_ >> 16) & 0x7FU) && f.len >= 1) {
    consumer_seen_ = true;
    consumer_last_ns_ = now_ns;
    return;
  }
  if ((rpdo_comm_.cob_id & co::kPdoInvalid) == 0 && f.id == (rpdo_comm_.cob_id & 0x7FF)) {
    handle_rpdo(f, now_ns);
  }
}

void EmulatedNode::handle_rpdo(const CanFrame& f, std::int64_t now_ns) noexcept {
  if (!operational()) return;
  if (faults.drop_rpdos > 0) {
    --faults.drop_rpdos;
    return;
  }
  const std::uint8_t size = rpdo_map_.byte_size();
  if (size == 0) return;
  if (f.len < size) {
    ++counters_.rpdo_length_errors;
    send_emcy(0x8210, static_cast<std::uint8_t>(error_register_ | 0x10));  // not processed: too short
    return;
  }
  const bool padded_fd = f.is_fd() && f.len == hal::fd_round_up_length(size);
  if (f.len > size && !padded_fd) {
    ++counters_.rpdo_length_errors;
    send_emcy(0x8220, static_cast<std::uint8_t>(error_register_ | 0x10));  // too long: processed
  }
  std::size_t off = 0;
  for (std::uint8_t i = 0; i < rpdo_map_.count; ++i) {
    const co::PdoEntry& e = rpdo_map_.entries[i];
    rpdo_value(e.index, e.subindex, co::read_le(f.payload(), off, e.bits / 8U));
    off += e.bits / 8U;
  }
  ++counters_.rpdos_received;
  rpdo_pending_ = true;
  rpdo_monitoring_ = true;  // CiA 301: deadline monitoring starts with the first RPDO
  last_rpdo_ns_ = now_ns;
}

void EmulatedNode::on_sync(std::uint8_t counter, std::int64_t now_ns) noexcept {
  if (faults.silent || !powered_) return;
  ++counters_.syncs;
  sync_ns_ = now_ns;
  on_sync_app(rpdo_pending_);
  rpdo_pending_ = false;
  if (!operational()) return;
  for (int i = 0; i < kMaxTpdos; ++i) {
    const co::PdoComm& c = tpdo_comm_[static_cast<std::size_t>(i)];
    if ((c.cob_id & co::kPdoInvalid) != 0 || tpdo_map_[static_cast<std::size_t>(i)].count == 0) continue;
    const std::uint32_t n = std::max<std::uint32_t>(c.transmission_type, 1);
    bool due = false;
    if (counter != 0 && sync_overflow_ >= 2 && c.sync_start != 0) {
      due = (static_cast<std::uint32_t>(counter) + 240U - c.sync_start) % n == 0;
    } else {
      due = tpdo_sync_count_[static_cast<std::size_t>(i)] % n == 0;
      ++tpdo_sync_count_[static_cast<std::size_t>(i)];
    }
    if (due) send_tpdo(i);
  }
}

void EmulatedNode::send_tpdo(int i) noexcept {
  if (faults.drop_tpdos > 0) {
    --faults.drop_tpdos;
    return;
  }
  const co::PdoMapping& m = tpdo_map_[static_cast<std::size_t>(i)];
  CanFrame f;
  f.id = tpdo_comm_[static_cast<std::size_t>(i)].cob_id & 0x7FF;
  const std::uint8_t size = m.byte_size();
  const bool fd = bus_.fd_enabled();
  f.len = fd ? hal::fd_round_up_length(size) : size;
  if (fd) f.flags = CanFrame::kFd | CanFrame::kBrs;
  std::size_t off = 0;
  for (std::uint8_t k = 0; k < m.count; ++k) {
    co::write_le(f.data, off, m.entries[k].bits / 8U, tpdo_value(m.entries[k].index, m.entries[k].subindex));
    off += m.entries[k].bits / 8U;
  }
  if (faults.malformed_tpdos > 0) {
    --faults.malformed_tpdos;
    f.len = fd ? (size > 8 ? 8 : static_cast<std::uint8_t>(size - 1)) : static_cast<std::uint8_t>(size - 1);
  }
  if (send(f)) ++counters_.tpdos_sent;
}

void EmulatedNode::poll(std::int64_t now_ns) noexcept {
  if (!powered_) return;
  // A silenced node is cut off the bus but alive: its own timers (RPDO deadline) keep running.
  if (heartbeat_ms_ > 0 && !faults.heartbeat_stopped && !faults.silent && now_ns >= next_heartbeat_ns_) {
    if (send(co::make_heartbeat(id_, nmt_))) ++counters_.heartbeats_sent;
    const std::int64_t period = static_cast<std::int64_t>(heartbeat_ms_) * 1'000'000;
    next_heartbeat_ns_ += period;
    if (next_heartbeat_ns_ <= now_ns) next_heartbeat_ns_ = now_ns + period;
  }
  const std::uint32_t consumer_ms = consumer_ & 0xFFFFU;
  if (consumer_seen_ && consumer_ms > 0 && operational() &&
      now_ns - consumer_last_ns_ > static_cast<std::int64_t>(consumer_ms) * 1'000'000) {
    consumer_seen_ = false;  // re-armed by the next heartbeat
    ++counters_.heartbeats_lost;
    on_heartbeat_lost();
  }
  if (rpdo_monitoring_ && rpdo_comm_.event_timer_ms > 0 && operational() &&
      now_ns - last_rpdo_ns_ > static_cast<std::int64_t>(rpdo_comm_.event_timer_ms) * 1'000'000) {
    rpdo_monitoring_ = false;  // re-armed by the next RPDO
    on_rpdo_timeout();
  }
}

bool EmulatedNode::handle_segmented(const co::SdoMessage& m) noexcept {
  using K = co::SdoMessage::Kind;
  auto abort_seg = [&](std::uint32_t code) {
    ++counters_.sdo_aborts;
    seg_.active = false;
    (void)send(co::make_sdo(id_, {K::kAbort, seg_.index, seg_.sub, 0, code}));
  };
  if (m.kind == K::kUploadRequest) {
    // Strings longer than 4 bytes (and empty ones) go segmented; the rest is expedited.
    const hal::eds::Entry* e = od_->find(m.index, m.subindex);
    if (e == nullptr || !e->is_string() || !e->readable()) return false;
    Stored* st = stored(m.index, m.subindex);
    if (st == nullptr || (st->str_len >= 1 && st->str_len <= 4)) {
      if (st == nullptr) return false;
      seg_.active = false;
      std::uint32_t v = 0;
      for (std::uint8_t i = 0; i < st->str_len; ++i) v |= static_cast<std::uint32_t>(st->str[i]) << (8 * i);
      (void)send(co::make_sdo(id_, {K::kUploadResponse, m.index, m.subindex, st->str_len, v}));
      return true;
    }
    seg_ = {};
    seg_.active = true;
    seg_.upload = true;
    seg_.index = m.index;
    seg_.sub = m.subindex;
    seg_.len = st->str_len;
    std::copy_n(st->str.begin(), st->str_len, seg_.data.begin());
    (void)send(co::make_sdo(id_, {K::kInitiateUploadSegmented, m.index, m.subindex, 0, static_cast<std::uint32_t>(seg_.len)}));
    return true;
  }
  if (m.kind == K::kInitiateDownloadSegmented) {
    seg_ = {};
    seg_.index = m.index;
    seg_.sub = m.subindex;
    const hal::eds::Entry* e = od_->find(m.index, m.subindex);
    if (e == nullptr) {
      abort_seg(od_->object(m.index) != nullptr ? ab::kNoSubindex : ab::kNoObject);
    } else if (!e->writable()) {
      abort_seg(ab::kReadOnly);
    } else if (!e->is_string()) {
      abort_seg(ab::kLengthMismatch);  // numbers fit an expedited transfer
    } else if (m.size_known && m.value > kMaxString) {
      abort_seg(0x06070012);  // length too high
    } else {
      seg_.active = true;
      seg_.upload = false;
      seg_.len = m.size_known ? m.value : 0;
      (void)send(co::make_sdo(id_, {K::kDownloadAck, m.index, m.subindex, 0, 0}));
    }
    return true;
  }
  if (m.kind == K::kUploadSegmentRequest) {
    if (!seg_.active || !seg_.upload || seg_.block != Segmented::Block::kNone) {
      abort_seg(ab::kBadCommand);
    } else if (m.toggle != seg_.toggle) {
      abort_seg(ab::kToggleBit);
    } else {
      co::SdoMessage r;
      r.kind = K::kUploadSegment;
      r.toggle = seg_.toggle;
      const std::size_t left = seg_.len - seg_.pos;
      r.segment_len = static_cast<std::uint8_t>(std::min<std::size_t>(left, 7));
      std::copy_n(seg_.data.begin() + static_cast<std::ptrdiff_t>(seg_.pos), r.segment_len, r.segment.begin());
      seg_.pos += r.segment_len;
      r.last = seg_.pos >= seg_.len;
      seg_.toggle = !seg_.toggle;
      if (r.last) seg_.active = false;
      (void)send(co::make_sdo(id_, r));
    }
    return true;
  }
  if (m.kind == K::kDownloadSegment) {
    if (!seg_.active || seg_.upload || seg_.block != Segmented::Block::kNone) {
      abort_seg(ab::kBadCommand);
    } else if (m.toggle != seg_.toggle) {
      abort_seg(ab::kToggleBit);
    } else if (seg_.pos + m.segment_len > kMaxString) {
      abort_seg(0x06070012);
    } else {
      std::copy_n(m.segment.begin(), m.segment_len, seg_.data.begin() + static_cast<std::ptrdiff_t>(seg_.pos));
      seg_.pos += m.segment_len;
      co::SdoMessage r;
      r.kind = K::kDownloadSegmentAck;
      r.toggle = seg_.toggle;
      seg_.toggle = !seg_.toggle;
      if (m.last) {
        seg_.active = false;
        if (seg_.len != 0 && seg_.pos != seg_.len) {
          abort_seg(ab::kLengthMismatch);
          return true;
        }
        if (Stored* st = stored(seg_.index, seg_.sub)) {
          st->str_len = static_cast<std::uint8_t>(seg_.pos);
          std::copy_n(seg_.data.begin(), seg_.pos, st->str.begin());
        }
      }
      (void)send(co::make_sdo(id_, r));
    }
    return true;
  }
  return false;
}

void EmulatedNode::send_sub_block() noexcept {
  // Block upload: seg_.pos = first byte of the sub-block; segments 1..blksize.
  std::size_t pos = seg_.pos;
  for (std::uint8_t seq = 1; seq <= seg_.blksize && pos < seg_.len; ++seq) {
    co::SdoMessage r;
    r.kind = co::SdoMessage::Kind::kBlockUploadSegment;
    r.seqno = seq;
    const std::size_t n = std::min<std::size_t>(seg_.len - pos, 7);
    std::copy_n(seg_.data.begin() + static_cast<std::ptrdiff_t>(pos), n, r.segment.begin());
    pos += n;
    r.last = pos >= seg_.len;
    (void)send(co::make_sdo(id_, r));
  }
}

// Block upload and download (CiA 301 §7.2.4.3.9-16). True if m belonged to a block transfer.
bool EmulatedNode::handle_block(const co::SdoMessage& m) noexcept {
  using K = co::SdoMessage::Kind;
  using B = Segmented::Block;
  auto abort_block = [&](std::uint32_t code) {
    ++counters_.sdo_aborts;
    seg_.active = false;
    seg_.block = B::kNone;
    (void)send(co::make_sdo(id_, {K::kAbort, seg_.index, seg_.sub, 0, code}));
  };
  const bool in_block = seg_.active && seg_.block != B::kNone;
  switch (m.kind) {
    case K::kBlockUploadInitiate: {
      seg_ = {};
      seg_.index = m.index;
      seg_.sub = m.subindex;
      const hal::eds::Entry* e = od_->find(m.index, m.subindex);
      if (e != nullptr && e->is_string() && e->readable()) {
        const Stored* st = stored(m.index, m.subindex);
        if (st == nullptr) {
          abort_block(ab::kUnsupportedAccess);
          return true;
        }
        seg_.len = st->str_len;
        std::copy_n(st->str.begin(), st->str_len, seg_.data.begin());
      } else {
        std::uint32_t value = 0;
        std::uint8_t size = 0;
        const std::uint32_t code = read_object(m.index, m.subindex, value, size);
        if (code != 0) {
          abort_block(code);
          return true;
        }
        seg_.len = size == 0 ? 4 : size;
        for (std::size_t i = 0; i < seg_.len; ++i) seg_.data[i] = static_cast<std::uint8_t>(value >> (8 * i));
      }
      if (seg_.len == 0) {  // an empty string: nothing to put in a segment
        abort_block(ab::kUnsupportedAccess);
        return true;
      }
      seg_.active = true;
      seg_.upload = true;
      seg_.block = B::kUploadStart;
      seg_.crc = m.crc;
      seg_.blksize = m.blksize;
      co::SdoMessage r{K::kBlockUploadResponse, m.index, m.subindex, 0, static_cast<std::uint32_t>(seg_.len)};
      r.crc = true;
      r.size_known = true;
      (void)send(co::make_sdo(id_, r));
      return true;
    }
    case K::kBlockUploadStart:
      if (!in_block || !seg_.upload || seg_.block != B::kUploadStart) {
        abort_block(ab::kBadCommand);
      } else {
        seg_.block = B::kSubBlock;
        send_sub_block();
      }
      return true;
    case K::kBlockUploadAck: {
      if (!in_block || !seg_.upload || seg_.block != B::kSubBlock) {
        abort_block(ab::kBadCommand);
        return true;
      }
      const std::size_t sent = std::min<std::size_t>(seg_.len - seg_.pos, 7U * seg_.blksize);
      if (7U * m.seqno > sent + 6) {
        abort_block(ab::kInvalidSequence);
        return true;
      }
      seg_.pos = std::min(seg_.len, seg_.pos + 7U * m.seqno);
      seg_.blksize = m.blksize;
      if (seg_.pos < seg_.len) {
        send_sub_block();
        return true;
      }
      seg_.block = B::kEnd;
      co::SdoMessage r{K::kBlockUploadEnd, 0, 0, 0, 0};
      r.unused = static_cast<std::uint8_t>((7 - seg_.len % 7) % 7);
      r.crc16 = seg_.crc ? co::sdo_block_crc({seg_.data.data(), seg_.len}) : 0;
      (void)send(co::make_sdo(id_, r));
      return true;
    }
    case K::kBlockUploadEndResponse:
      if (!in_block || !seg_.upload || seg_.block != B::kEnd) {
        abort_block(ab::kBadCommand);
      } else {
        seg_.active = false;
        seg_.block = B::kNone;
      }
      return true;
    case K::kBlockDownloadInitiate: {
      seg_ = {};
      seg_.index = m.index;
      seg_.sub = m.subindex;
      const hal::eds::Entry* e = od_->find(m.index, m.subindex);
      if (e == nullptr) {
        abort_block(od_->object(m.index) != nullptr ? ab::kNoSubindex : ab::kNoObject);
      } else if (!e->writable()) {
        abort_block(ab::kReadOnly);
      } else if (!e->is_string()) {
        abort_block(ab::kLengthMismatch);  // numbers fit an expedited transfer
      } else if (m.size_known && m.value > kMaxString) {
        abort_block(0x06070012);  // length too high
      } else {
        seg_.active = true;
        seg_.upload = false;
        seg_.block = B::kSubBlock;
        seg_.crc = m.crc;
        seg_.size_known = m.size_known;
        seg_.len = m.size_known ? m.value : 0;
        seg_.blksize = sdo_block_size >= 1 && sdo_block_size <= co::kSdoMaxBlockSize ? sdo_block_size : co::kSdoMaxBlockSize;
        co::SdoMessage r{K::kBlockDownloadResponse, m.index, m.subindex, 0, 0};
        r.crc = true;
        r.blksize = seg_.blksize;
        (void)send(co::make_sdo(id_, r));
      }
      return true;
    }
    case K::kBlockDownloadSegment:
      if (!in_block || seg_.upload || seg_.block != B::kSubBlock) {
        abort_block(ab::kBadCommand);
        return true;
      }
      if (m.seqno == seg_.ackseq + 1 && !seg_.last_seen) {
        if (seg_.pos + 7 > seg_.data.size()) {
          abort_block(0x06070012);
          return true;
        }
        std::copy_n(m.segment.begin(), 7, seg_.data.begin() + static_cast<std::ptrdiff_t>(seg_.pos));
        seg_.pos += 7;
        ++seg_.ackseq;
        seg_.last_seen = m.last;
      }  // else out of sequence after a loss: discarded, the client repeats it after the ack
      if (m.last || m.seqno == seg_.blksize) {
        co::SdoMessage r{K::kBlockDownloadAck, 0, 0, 0, 0};
        r.seqno = seg_.ackseq;
        r.blksize = seg_.blksize;
        seg_.ackseq = 0;
        if (seg_.last_seen) seg_.block = B::kEnd;
        (void)send(co::make_sdo(id_, r));
      }
      return true;
    case K::kBlockDownloadEnd: {
      if (!in_block || seg_.upload || seg_.block != B::kEnd) {
        abort_block(ab::kBadCommand);
        return true;
      }
      const std::size_t len = seg_.pos - std::min<std::size_t>(seg_.pos, m.unused);
      if (len > kMaxString || (seg_.size_known && len != seg_.len)) {
        abort_block(ab::kLengthMismatch);
        return true;
      }
      if (seg_.crc && co::sdo_block_crc({seg_.data.data(), len}) != m.crc16) {
        abort_block(ab::kCrcError);
        return true;
      }
      if (Stored* st = stored(seg_.index, seg_.sub)) {
        st->str_len = static_cast<std::uint8_t>(len);
        std::copy_n(seg_.data.begin(), len, st->str.begin());
      }
      seg_.active = false;
      seg_.block = B::kNone;
      (void)send(co::make_sdo(id_, {K::kBlockDownloadEndResponse, seg_.index, seg_.sub, 0, 0}));
      return true;
    }
    default:
      return false;
  }
}

void EmulatedNode::handle_sdo(const CanFrame& f) noexcept {
  co::SdoMessage m;
  // Inside a block download's sub-block every frame is a segment (they carry no command byte).
  const bool sub_block = seg_.active && !seg_.upload && seg_.block == Segmented::Block::kSubBlock;
  const co::Parse p = sub_block ? co::parse_sdo_block_segment(f, id_, true, m) : co::parse_sdo(f, id_, true, m);
  ++counters_.sdo_requests;
  auto reply_abort = [&](std::uint32_t code) {
    ++counters_.sdo_aborts;
    (void)send(co::make_sdo(id_, {co::SdoMessage::Kind::kAbort, m.index, m.subindex, 0, code}));
  };
  if (p != co::Parse::kOk) {
    if (sub_block) {  // segment number 0: the transfer cannot continue
      m.index = seg_.index;
      m.subindex = seg_.sub;
      seg_.active = false;
      seg_.block = Segmented::Block::kNone;
      reply_abort(ab::kInvalidSequence);
    } else if (f.len == 8) {
      reply_abort(ab::kBadCommand);
    }
    return;
  }
  if (m.kind == co::SdoMessage::Kind::kAbort) {  // client gave up
    seg_.active = false;
    return;
  }
  if (handle_block(m)) return;
  if (handle_segmented(m)) return;
  if (m.kind != co::SdoMessage::Kind::kUploadRequest && m.kind != co::SdoMessage::Kind::kDownloadRequest) {
    reply_abort(ab::kBadCommand);
    return;
  }
  seg_.active = false;  // a new request ends any segmented or block transfer
  seg_.block = Segmented::Block::kNone;
  if (m.kind == co::SdoMessage::Kind::kUploadRequest) {
    std::uint32_t value = 0;
    std::uint8_t size = 0;
    const std::uint32_t code = read_object(m.index, m.subindex, value, size);
    if (code != 0) {
      reply_abort(code);
      return;
    }
    (void)send(co::make_sdo(id_, {co::SdoMessage::Kind::kUploadResponse, m.index, m.subindex, size, value}));
    return;
  }
  // Download: check the size against the object first.
  std::uint32_t old = 0;
  std::uint8_t size = 0;
  std::uint32_t code = read_object(m.index, m.subindex, old, size);
  if (code == ab::kWriteOnly) code = 0;
  if (code == 0 && m.size != 0 && m.size != size) code = ab::kLengthMismatch;
  if (code == 0) code = write_object(m.index, m.subindex, m.value, size);
  if (code != 0) {
    reply_abort(code);
    return;
  }
  (void)send(co::make_sdo(id_, {co::SdoMessage::Kind::kDownloadAck, m.index, m.subindex, 0, 0}));
}

std::uint32_t EmulatedNode::read_object(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                                        std::uint8_t& size) noexcept {
  // The EDS is the object dictionary: what it does not list does not exist.
  const hal::eds::Entry* e = od_->find(index, sub);
  if (e == nullptr) return od_->object(index) != nullptr ? ab::kNoSubindex : ab::kNoObject;
  if (!e->readable()) {
    size = static_cast<std::uint8_t>((e->bits() + 7) / 8);
    return ab::kWriteOnly;
  }
  auto one = [&](std::uint32_t v, std::uint8_t s) -> std::uint32_t {
    if (sub != 0) return ab::kNoSubindex;
    value = v;
    size = s;
    return 0;
  };
  if (index == pr::kDeviceType) return one(device_type_, 4);
  if (index == pr::kErrorRegister) return one(error_register_, 1);
  if (index == pr::kProducerHeartbeat) return one(heartbeat_ms_, 2);
  if (index == pr::kSyncOverflow) return one(sync_overflow_, 1);
  if (index == pr::kConsumerHeartbeat) {
    if (sub == 0) {
      value = 1;
      size = 1;
      return 0;
    }
    if (sub != 1) return ab::kNoSubindex;
    value = consumer_;
    size = 4;
    return 0;
  }
  if (index == pr::kRpdoComm || index == pr::kTpdoComm || index == pr::kTpdoComm + 1 ||
      index == pr::kTpdoComm + 2) {
    const bool tpdo = index != pr::kRpdoComm;
    const co::PdoComm& c = tpdo ? tpdo_comm_[index - pr::kTpdoComm] : rpdo_comm_;
    switch (sub) {
      case 0: value = tpdo ? 6 : 5; size = 1; return 0;
      case pr::kCommCobId: value = c.cob_id; size = 4; return 0;
      case pr::kCommTransmissionType: value = c.transmission_type; size = 1; return 0;
      case pr::kCommEventTimer: value = c.event_timer_ms; size = 2; return 0;
      case pr::kCommSyncStart:
        if (!tpdo) return ab::kNoSubindex;
        value = c.sync_start;
        size = 1;
        return 0;
      default: return ab::kNoSubindex;
    }
  }
  if (index == pr::kRpdoMap || (index >= pr::kTpdoMap && index < pr::kTpdoMap + kMaxTpdos)) {
    const co::PdoMapping& m = index == pr::kRpdoMap ? rpdo_map_ : tpdo_map_[index - pr::kTpdoMap];
    if (sub == 0) {
      value = m.count;
      size = 1;
      return 0;
    }
    if (sub > co::kMaxPdoEntries) return ab::kNoSubindex;
    value = m.entries[sub - 1U].encode();
    size = 4;
    return 0;
  }
  const std::uint32_t code = read_app(index, sub, value, size);
  if (code != ab::kNoObject && code != ab::kNoSubindex) return code;
  const Stored* st = stored(index, sub);
  if (st == nullptr || st->size == 0) return ab::kUnsupportedAccess;  // 64-bit/domain, strings above
  value = st->value;
  size = st->size;
  return 0;
}

std::uint32_t EmulatedNode::write_mapping(co::PdoMapping& m, const co::PdoComm& c, bool tpdo,
                                          std::uint8_t sub, std::uint32_t value) noexcept {
  if ((c.cob_id & co::kPdoInvalid) == 0) return ab::kDeviceState;  // disable the PDO first
  const std::uint8_t max_bytes = bus_.fd_enabled() ? 64 : 8;
  if (sub == 0) {
    const std::uint8_t max_entries = &m == &rpdo_map_ ? rpdo_max_entries_ : tpdo_max_entries_[static_cast<std::size_t>(&m - tpdo_map_.data())];
    if (value > max_entries) return ab::kValueRange;
    unsigned bits = 0;
    for (std::uint32_t i = 0; i < value; ++i) {
      const co::PdoEntry& e = m.entries[i];
      if (e.bits == 0 || !(tpdo ? tpdo_mappable(e) : rpdo_mappable(e)) || !eds_mappable(e, tpdo)) return ab::kCannotMap;
      bits += e.bits;
    }
    if (bits > 8U * max_bytes) return ab::kPdoTooLong;
    m.count = static_cast<std::uint8_t>(value);
    return 0;
  }
  if (m.count != 0) return ab::kUnsupportedAccess;  // CiA 301: set sub 0 to 0 before changing entries
  if (sub > co::kMaxPdoEntries) return ab::kNoSubindex;
  const co::PdoEntry e = co::PdoEntry::decode(value);
  if (!(tpdo ? tpdo_mappable(e) : rpdo_mappable(e)) || !eds_mappable(e, tpdo)) return ab::kCannotMap;
  m.entries[sub - 1U] = e;
  return 0;
}

std::uint32_t EmulatedNode::write_object(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                                         std::uint8_t /*size*/) noexcept {
  const hal::eds::Entry* e = od_->find(index, sub);
  if (e == nullptr) return od_->object(index) != nullptr ? ab::kNoSubindex : ab::kNoObject;
  if (!e->writable()) return ab::kReadOnly;
  if (index == pr::kDeviceType || index == pr::kErrorRegister) return ab::kReadOnly;
  if (index == pr::kProducerHeartbeat) {
    heartbeat_ms_ = static_cast<std::uint16_t>(value);
    return 0;
  }
  if (index == pr::kConsumerHeartbeat) {
    if (sub == 0) return ab::kReadOnly;
    if (sub != 1) return ab::kNoSubindex;
    consumer_ = value & 0x007FFFFFU;
    consumer_seen_ = false;
    return 0;
  }
  if (index == pr::kSyncOverflow) {
    if (value == 1 || value > 240) return ab::kValueRange;
    sync_overflow_ = static_cast<std::uint8_t>(value);
    return 0;
  }
  if (index == pr::kRpdoComm || (index >= pr::kTpdoComm && index < pr::kTpdoComm + kMaxTpdos)) {
    const bool tpdo = index != pr::kRpdoComm;
    co::PdoComm& c = tpdo ? tpdo_comm_[index - pr::kTpdoComm] : rpdo_comm_;
    switch (sub) {
      case 0: return ab::kReadOnly;
      case pr::kCommCobId: {
        const bool was_valid = (c.cob_id & co::kPdoInvalid) == 0;
        const bool valid = (value & co::kPdoInvalid) == 0;
        if ((value & 0x1FFFF800U & ~co::kPdoInvalid) != 0) return ab::kValueRange;  // 11-bit only
        if (was_valid && valid && (value & 0x7FF) != (c.cob_id & 0x7FF)) return ab::kValueRange;
        c.cob_id = value;
        if (tpdo && valid) tpdo_sync_count_[index - pr::kTpdoComm] = 0;
        return 0;
      }
      case pr::kCommTransmissionType:
        if (value == 0 || value > 240) return ab::kValueRange;  // synchronous cyclic only
        c.transmission_type = static_cast<std::uint8_t>(value);
        return 0;
      case pr::kCommEventTimer:
        c.event_timer_ms = static_cast<std::uint16_t>(value);
        return 0;
      case pr::kCommSyncStart:
        if (!tpdo) return ab::kNoSubindex;
        if (value > 240) return ab::kValueRange;
        c.sync_start = static_cast<std::uint8_t>(value);
        return 0;
      default: return ab::kNoSubindex;
    }
  }
  if (index == pr::kRpdoMap) return write_mapping(rpdo_map_, rpdo_comm_, false, sub, value);
  if (index >= pr::kTpdoMap && index < pr::kTpdoMap + kMaxTpdos) {
    return write_mapping(tpdo_map_[index - pr::kTpdoMap], tpdo_comm_[index - pr::kTpdoMap], true, sub, value);
  }
  const std::uint32_t code = write_app(index, sub, value, 0);
  if (code != ab::kNoObject && code != ab::kNoSubindex) return code;
  Stored* st = stored(index, sub);
  if (st == nullptr || st->size == 0) return ab::kUnsupportedAccess;
  st->value = value;
  return 0;
}

// ---------------------------------------------------------------- drive
namespace cia = hal::cia402;

EmulatedDrive::EmulatedDrive(hal::CanTransport& bus, std::uint8_t node_id, const cia::JointScaling& scaling,
                             std::shared_ptr<const hal::eds::DeviceDescription> od)
    : EmulatedNode(bus, node_id, od != nullptr ? std::move(od) : hal::eds::generic_drive()),
      scaling_(scaling),
      supported_modes_(static_cast<std::uint32_t>(object_dictionary().value(cia::kSupportedModes, 0).value_or(1U << 9))) {}

void EmulatedDrive::on_controlword(std::uint16_t cw) noexcept {
  (void)sm_.on_controlword(cw);
  const bool start_edge = (cw & cia::kCwHomingStart) != 0 && (last_cw_ & cia::kCwHomingStart) == 0;
  last_cw_ = cw;
  if (mode_ != cia::kModeHoming || !start_edge || !sm_.torque_enabled()) return;
  start_homing(static_cast<std::int8_t>(parameter(cia::kHomingMethod, 0)));
}

std::int64_t EmulatedDrive::raw_counts() const noexcept { return scaling_.position_counts(sample_.position_rad); }

bool EmulatedDrive::switch_active(std::int64_t raw) const noexcept {
  return homing_sense_ > 0 ? raw >= homing_edge_ : raw <= homing_edge_;
}

void EmulatedDrive::start_homing(std::int8_t method) noexcept {
  homing_attained_ = false;
  homing_error_ = false;
  homing_stopped_ = false;
  homing_phase_ = HomingPhase::kIdle;
  homing_v_ref_ = 0.0;
  homing_prev_ns_ = -1;
  homing_target_limit_ = 0;
  homing_reverse_limit_ = 0;
  const std::int64_t raw = raw_counts();
  homing_prev_raw_ = raw;
  if (method == 35 || method == 37) {  // home on the current position: it becomes the home offset
    homing_done(raw);
    homing_stopped_ = true;
    homing_hold_raw_ = raw;
    return;
  }
  const HomingFixture& fx = homing_fixture;
  // Which switch (edge and sense), the direction of the last approach, index pulse or not.
  double edge_rad = std::numeric_limits<double>::quiet_NaN();
  homing_index_ = method <= 14 || method == 33 || method == 34;
  switch (method) {
    case 1: case 17: edge_rad = fx.negative_limit_rad; homing_sense_ = -1; homing_final_dir_ = 1; homing_target_limit_ = -1; break;
    case 2: case 18: edge_rad = fx.positive_limit_rad; homing_sense_ = 1; homing_final_dir_ = -1; homing_target_limit_ = 1; break;
    case 3: case 19: edge_rad = fx.home_switch_rad; homing_sense_ = 1; homing_final_dir_ = -1; break;
    case 4: case 20: edge_rad = fx.home_switch_rad; homing_sense_ = 1; homing_final_dir_ = 1; break;
    case 5: case 21: edge_rad = fx.home_switch_rad; homing_sense_ = -1; homing_final_dir_ = 1; break;
    case 6: case 22: edge_rad = fx.home_switch_rad; homing_sense_ = -1; homing_final_dir_ = -1; break;
    case 33: homing_final_dir_ = -1; break;
    case 34: homing_final_dir_ = 1; break;
    default: {
      // 7-14, 23-30: a home switch cam with reversal at a limit switch (CiA 402 / 402-2). Per
      // method: the edge (lower or upper) and the direction of the last approach; 7-10, 23-26
      // search the cam positive first, 11-14, 27-30 negative.
      const int m = method >= 23 && method <= 30 ? method - 16 : method;
      if (m < 7 || m > 14) {
        homing_fail();  // 0 (no method); the reserved and vendor ones are refused when written (0x06090030)
        return;
      }
      static constexpr bool kUpper[8] = {false, false, true, true, true, true, false, false};
      static constexpr int kFinal[8] = {-1, 1, -1, 1, 1, -1, 1, -1};
      const bool upper = kUpper[m - 7];
      homing_sense_ = upper ? -1 : 1;  // near its edge the cam is active below the upper, above the lower one
      homing_final_dir_ = kFinal[m - 7];
      homing_reverse_limit_ = m <= 10 ? 1 : -1;
      if (std::isfinite(fx.home_switch_rad) && std::isfinite(fx.home_switch_upper_rad)) {
        // Lower and upper in raw counts (the drive's direction, whatever the joint's sign).
        const std::int64_t a = scaling_.position_counts(fx.home_switch_rad);
        const std::int64_t b = scaling_.position_counts(fx.home_switch_upper_rad);
        homing_cam_lo_ = std::min(a, b);
        homing_cam_hi_ = std::max(a, b);
        homing_edge_ = upper ? homing_cam_hi_ : homing_cam_lo_;
      } else {
        homing_cam_lo_ = 0;
        homing_cam_hi_ = -1;  // not fitted: the search ends at the second limit switch (or the master's timeout)
        homing_edge_ = upper ? std::numeric_limits<std::int64_t>::min() : std::numeric_limits<std::int64_t>::max();
      }
      break;
    }
  }
  if (parameter(cia::kHomingSpeeds, 1) == 0 || parameter(cia::kHomingSpeeds, 2) == 0) {
    homing_fail();  // a drive cannot search without speeds
    return;
  }
  if (method == 33 || method == 34) {
    homing_phase_ = HomingPhase::kIndex;
    homing_dir_ = homing_final_dir_;
    return;
  }
  // A switch that is not fitted: the drive searches on in the first direction (the master's
  // timeout, or a limit switch, ends it). Its edge then lies beyond any count.
  if (homing_reverse_limit_ == 0) {
    homing_edge_ = std::isfinite(edge_rad) ? scaling_.position_counts(edge_rad)
                                           : (homing_sense_ > 0 ? std::numeric_limits<std::int64_t>::max()
                                                                : std::numeric_limits<std::int64_t>::min());
  }
  homing_side_active_ = homing_final_dir_ * homing_sense_ < 0;
  if (homing_reverse_limit_ != 0 && !(homing_cam_lo_ <= raw && raw <= homing_cam_hi_)) {
    homing_dir_ = homing_reverse_limit_;  // search the cam in the method's initial direction
    homing_phase_ = HomingPhase::kSeek;
    return;
  }
  // First search: toward the edge, i.e. away from the side the switch is on now.
  homing_dir_ = switch_active(raw) ? -homing_sense_ : homing_sense_;
  homing_phase_ = HomingPhase::kSearch;
}

void EmulatedDrive::homing_done(std::int64_t home_raw) noexcept {
  home_shift_ = home_raw - static_cast<std::int32_t>(parameter(cia::kHomeOffset, 0));
  homing_attained_ = true;
  homing_phase_ = HomingPhase::kStop;
}

void EmulatedDrive::homing_fail() noexcept {
  homing_error_ = true;
  homing_attained_ = false;
  homing_phase_ = HomingPhase::kStop;
}

void EmulatedDrive::homing_step() noexcept {
  if (homing_phase_ == HomingPhase::kIdle) return;
  if (mode_ != cia::kModeHoming || !sm_.torque_enabled()) {
    // Interrupted (disabled, or another mode): the search ends where it is.
    if (homing_phase_ != HomingPhase::kStop) homing_attained_ = false;
    homing_phase_ = HomingPhase::kIdle;
    homing_v_ref_ = 0.0;
    homing_stopped_ = true;
    return;
  }
  const double dt = homing_prev_ns_ < 0 ? 0.0 : std::clamp(static_cast<double>(sync_ns_ - homing_prev_ns_) * 1e-9, 0.0, 0.01);
  homing_prev_ns_ = sync_ns_;
  const std::int64_t raw = raw_counts();
  const std::int64_t prev = homing_prev_raw_;
  homing_prev_raw_ = raw;
  const HomingFixture& fx = homing_fixture;
  std::int64_t index_from = prev;
  // A limit switch in the direction of the search, where the method does not look for one.
  if (homing_phase_ != HomingPhase::kStop) {
    const bool neg = std::isfinite(fx.negative_limit_rad) && raw <= scaling_.position_counts(fx.negative_limit_rad);
    const bool pos = std::isfinite(fx.positive_limit_rad) && raw >= scaling_.position_counts(fx.positive_limit_rad);
    if (homing_phase_ == HomingPhase::kSeek && homing_dir_ == homing_reverse_limit_ && (homing_dir_ < 0 ? neg : pos)) {
      homing_dir_ = -homing_dir_;  // the cam lies behind: reverse once, at the search speed
    } else if ((homing_dir_ < 0 && neg && homing_target_limit_ != -1) || (homing_dir_ > 0 && pos && homing_target_limit_ != 1)) {
      homing_fail();
    }
  }
  if (homing_phase_ == HomingPhase::kSeek) {
    // The cam found (entered, or passed within this period): from here the method's edge is
    // approached as for 3-6, the cam seen as active on its side of that edge.
    if (homing_cam_lo_ <= homing_cam_hi_ && std::max(prev, raw) >= homing_cam_lo_ && std::min(prev, raw) <= homing_cam_hi_) {
      homing_dir_ = switch_active(raw) ? -homing_sense_ : homing_sense_;
      homing_phase_ = HomingPhase::kSearch;
    }
  }
  switch (homing_phase_) {
    case HomingPhase::kSearch:
    case HomingPhase::kBack:
    case HomingPhase::kFinal:
      if (switch_active(prev) != switch_active(raw)) {
        const bool on_active = switch_active(raw);
        if (homing_phase_ == HomingPhase::kFinal) {
          if (homing_index_) {
            homing_phase_ = HomingPhase::kIndex;
            index_from = homing_edge_;  // the first index pulse after the edge (maybe within this period)
          } else {
            homing_done(homing_edge_);
          }
        } else if (on_active == homing_side_active_) {
          homing_phase_ = HomingPhase::kFinal;  // on the side the last approach starts from
          homing_dir_ = homing_final_dir_;
        } else {
          homing_phase_ = HomingPhase::kBack;   // crossed to the wrong side: back across
          homing_dir_ = -homing_final_dir_;
        }
      }
      break;
    default: break;
  }
  if (homing_phase_ == HomingPhase::kIndex && fx.index_pulse) {
    const auto cpr = static_cast<std::int64_t>(std::llround(scaling_.counts_per_rev));
    const std::int64_t from = index_from;
    const std::int64_t phase = fx.index_phase_counts;
    auto fmod = [cpr](std::int64_t a) { return ((a % cpr) + cpr) % cpr; };
    if (cpr > 0 && homing_dir_ > 0) {
      const std::int64_t p = from + 1 + fmod(phase - (from + 1));
      if (p <= raw) homing_done(p);
    } else if (cpr > 0 && homing_dir_ < 0) {
      const std::int64_t p = from - 1 - fmod((from - 1) - phase);
      if (p >= raw) homing_done(p);
    }
  }
  // The speed profile: ramp at the homing acceleration toward the phase's speed (0 once stopping).
  double target = 0.0;
  if (homing_phase_ == HomingPhase::kSeek || homing_phase_ == HomingPhase::kSearch || homing_phase_ == HomingPhase::kBack) {
    target = homing_dir_ * static_cast<double>(parameter(cia::kHomingSpeeds, 1));
  } else if (homing_phase_ == HomingPhase::kFinal || homing_phase_ == HomingPhase::kIndex) {
    target = homing_dir_ * static_cast<double>(parameter(cia::kHomingSpeeds, 2));
  }
  const double acc = static_cast<double>(parameter(cia::kHomingAcceleration, 0));
  const double step = acc > 0.0 ? acc * dt : std::abs(target - homing_v_ref_);
  homing_v_ref_ += std::clamp(target - homing_v_ref_, -step, step);
  if (homing_phase_ == HomingPhase::kStop && homing_v_ref_ == 0.0 && !homing_stopped_) {
    homing_stopped_ = true;  // the speed profile has stopped: the drive holds the position it reached
    homing_hold_raw_ = raw;
  }
}

std::int32_t EmulatedDrive::position_counts() const noexcept {
  return static_cast<std::int32_t>(static_cast<std::uint32_t>(
      static_cast<std::int64_t>(scaling_.position_counts(sample_.position_rad)) - home_shift_));
}

std::uint16_t EmulatedDrive::statusword() const noexcept {
  std::uint16_t sw = sm_.statusword();
  if (mode_ == cia::kModeHoming) {
    if (homing_attained_) sw = static_cast<std::uint16_t>(sw | cia::kSwHomingAttained);
    if (homing_error_) sw = static_cast<std::uint16_t>(sw | cia::kSwHomingError);
    if (homing_stopped_) sw = static_cast<std::uint16_t>(sw | cia::kSwTargetReached);
  }
  return sw;
}

void EmulatedDrive::on_reset_app() noexcept {
  sm_.reset();
  sm_.step();  // self-test done at boot: Not Ready To Switch On -> Switch On Disabled (T1)
  mode_ = 0;
  controlword_ = pending_cw_ = 0;
  target_permille_ = pending_target_ = 0;
  target_position_ = pending_position_ = 0;
  target_velocity_ = pending_velocity_ = 0;
  torque_offset_ = pending_offset_ = 0;
  target_velocity_ff_rad_s_ = 0.0;
  target_position_ns_ = -1;
  max_permille_ = 1000;
  abort_option_ = 1;
  abort_quick_stop_ = false;
  home_shift_ = 0;  // an incremental encoder forgets its home at power-on / reset node
  homing_attained_ = homing_error_ = false;
  homing_phase_ = HomingPhase::kIdle;
  homing_stopped_ = true;
  homing_v_ref_ = 0.0;
  last_cw_ = 0;
  applied_nm_ = 0.0;
  was_fault_ = false;
  error_register_ = 0;
}

void EmulatedDrive::fault(std::uint16_t code, std::uint8_t reg) noexcept {
  sm_.raise_fault();
  error_register_ = static_cast<std::uint8_t>(reg | 0x01);
  applied_nm_ = 0.0;
  send_emcy(code, error_register_);
}

void EmulatedDrive::inject_fault(std::uint16_t emcy_code) noexcept {
  const std::uint8_t reg = (emcy_code & 0xF000) == 0x2000 ? 0x02 : (emcy_code & 0xF000) == 0x4000 ? 0x08 : 0x20;
  fault(emcy_code, reg);
}

void EmulatedDrive::on_rpdo_timeout() noexcept { fault(pr::kEmcyRpdoTimeout, 0x10); }

void EmulatedDrive::on_heartbeat_lost() noexcept {
  // CiA 402 abort connection option code (0x6007): what a lost master heartbeat does.
  switch (abort_option_) {
    case 1:  // fault signal
      fault(pr::kEmcyHeartbeat, 0x10);
      break;
    case 2:  // disable voltage command: Switch On Disabled, torque off at once
      (void)sm_.on_controlword(cia::kCwDisableVoltage);
      applied_nm_ = 0.0;
      send_emcy(pr::kEmcyHeartbeat, static_cast<std::uint8_t>(error_register_ | 0x11));
      break;
    case 3:  // quick stop command, then Switch On Disabled (quick stop option code 2, see below)
      (void)sm_.on_controlword(cia::kCwQuickStop);
      abort_quick_stop_ = sm_.state() == cia::State::kQuickStopActive;
      applied_nm_ = 0.0;
      send_emcy(pr::kEmcyHeartbeat, static_cast<std::uint8_t>(error_register_ | 0x11));
      break;
    default:  // 0: no action (the heartbeat event is counted)
      break;
  }
}

DriveLoopGains EmulatedDrive::loop_gains() noexcept {
  DriveLoopGains g;
  const hal::eds::DeviceDescription& od = object_dictionary();
  if (od.find(0x2300, 1) != nullptr) g.kp_permille_per_rad = parameter(0x2300, 1);
  if (od.find(0x2300, 2) != nullptr) g.kd_permille_per_rad_s = parameter(0x2300, 2);
  if (od.find(0x2300, 3) != nullptr) g.kv_permille_per_rad_s = parameter(0x2300, 3);
  if (od.find(0x2300, 4) != nullptr) g.velocity_ff_permille = parameter(0x2300, 4);
  return g;
}

void EmulatedDrive::update_torque() noexcept {
  if (mode_ == cia::kModeHoming && sm_.torque_enabled() && homing_phase_ != HomingPhase::kIdle) {
    // The homing motion: the drive's velocity loop on the ramped speed (counts/s, drive side);
    // once stopped its position loop holds where the profile ended (gains 0x2300, as in CSP).
    const DriveLoopGains g = loop_gains();
    double permille = 0.0;
    if (homing_stopped_) {
      const double error = scaling_.direction * static_cast<double>(homing_hold_raw_ - raw_counts()) * scaling_.rad_per_count();
      permille = scaling_.direction * (g.kp_permille_per_rad * error - g.kd_permille_per_rad_s * sample_.velocity_rad_s);
    } else {
      const double target = scaling_.velocity_rad_s(static_cast<std::int32_t>(std::llround(homing_v_ref_)));
      permille = scaling_.direction * g.kv_permille_per_rad_s * (target - sample_.velocity_rad_s);
    }
    const double lim = max_permille_;
    applied_nm_ = scaling_.torque_nm(static_cast<std::int16_t>(std::clamp(std::nearbyint(permille), -lim, lim)));
    return;
  }
  if (!sm_.torque_enabled() || !cia::is_cyclic_mode(mode_)) {
    applied_nm_ = 0.0;
    return;
  }
  const double lim = max_permille_;
  double permille = target_permille_;
  if (mode_ != cia::kModeCyclicSyncTorque) {
    permille = torque_offset_;  // the feed-forward 0x60B2 (0 unless mapped), then the drive's loop
    // The drive's own loop, in joint units: counts -> rad with the drive's scaling (homing shift
    // included for the position), the result in per mille of the rated torque.
    const DriveLoopGains g = loop_gains();
    const double dir = scaling_.direction;
    const double q_dot = sample_.velocity_rad_s;
    if (mode_ == cia::kModeCyclicSyncPosition) {
      const double error = dir * static_cast<double>(static_cast<std::int64_t>(target_position_) -
                                                     static_cast<std::int64_t>(position_counts())) *
                           scaling_.rad_per_count();
      // Damping on the velocity error: the target's own rate (velocity feed-forward, as a drive's
      // interpolator derives it) minus the measured velocity.
      permille += dir * (g.kp_permille_per_rad * error + g.kd_permille_per_rad_s * (g.velocity_ff_permille * 1e-3 * target_velocity_ff_rad_s_ - q_dot));  // joint side -> drive side
    } else {
      const double target = scaling_.velocity_rad_s(target_velocity_);
      permille += dir * g.kv_permille_per_rad_s * (target - q_dot);
    }
  }
  const double t = std::clamp(std::nearbyint(permille), -lim, lim);
  applied_nm_ = scaling_.torque_nm(static_cast<std::int16_t>(t));
}

void EmulatedDrive::on_sync_app(bool new_rpdo) noexcept {
  if (abort_quick_stop_) {
    // Quick stop option code 2 (0x605A, not configurable here): stop, then Switch On Disabled
    // (T12). In cyclic synchronous torque mode the stop is immediate (torque off), so T12 follows
    // at the next SYNC, before any RPDO: a stuck master's "enable operation" cannot resume (T16).
    abort_quick_stop_ = false;
    if (sm_.state() == cia::State::kQuickStopActive) (void)sm_.on_controlword(cia::kCwDisableVoltage);
  }
  if (new_rpdo) {
    controlword_ = pending_cw_;
    target_permille_ = pending_target_;
    if (mode_ == cia::kModeCyclicSyncPosition && target_position_ns_ >= 0 && sync_ns_ > target_position_ns_) {
      target_velocity_ff_rad_s_ = scaling_.direction * static_cast<double>(static_cast<std::int64_t>(pending_position_) -
                                                                          static_cast<std::int64_t>(target_position_)) *
                                  scaling_.rad_per_count() * 1e9 / static_cast<double>(sync_ns_ - target_position_ns_);
    } else {
      target_velocity_ff_rad_s_ = 0.0;
    }
    target_position_ns_ = sync_ns_;
    target_position_ = pending_position_;
    target_velocity_ = pending_velocity_;
    torque_offset_ = pending_offset_;
    on_controlword(controlword_);
  }
  sm_.step();
  const bool is_fault = sm_.state() == cia::State::kFault;
  if (was_fault_ && !is_fault) {
    error_register_ = 0;
    send_emcy(0x0000, 0);  // error reset
  }
  was_fault_ = is_fault || sm_.state() == cia::State::kFaultReactionActive;
  homing_step();
  update_torque();
}

void EmulatedDrive::rpdo_value(std::uint16_t index, std::uint8_t sub, std::uint32_t value) noexcept {
  if (sub != 0) return;
  if (index == cia::kControlword) pending_cw_ = static_cast<std::uint16_t>(value);
  if (index == cia::kTargetTorque) pending_target_ = static_cast<std::int16_t>(static_cast<std::uint16_t>(value));
  if (index == cia::kTargetPosition) pending_position_ = static_cast<std::int32_t>(value);
  if (index == cia::kTargetVelocity) pending_velocity_ = static_cast<std::int32_t>(value);
  if (index == cia::kTorqueOffset) pending_offset_ = static_cast<std::int16_t>(static_cast<std::uint16_t>(value));
}

bool EmulatedDrive::tpdo_mappable(const co::PdoEntry& e) const noexcept {
  if (e.subindex != 0) return false;
  switch (e.index) {
    case cia::kStatusword: return e.bits == 16;
    case cia::kPositionActual: return e.bits == 32;
    case cia::kVelocityActual: return e.bits == 32;
    case cia::kTorqueActual: return e.bits == 16;
    case cia::kModesOfOperationDisplay: return e.bits == 8;
    default: return false;
  }
}

bool EmulatedDrive::rpdo_mappable(const co::PdoEntry& e) const noexcept {
  if (e.subindex != 0) return false;
  return (e.index == cia::kControlword && e.bits == 16) || (e.index == cia::kTargetTorque && e.bits == 16) ||
         (e.index == cia::kTargetPosition && e.bits == 32) || (e.index == cia::kTargetVelocity && e.bits == 32) ||
         (e.index == cia::kTorqueOffset && e.bits == 16);
}

std::uint32_t EmulatedDrive::tpdo_value(std::uint16_t index, std::uint8_t /*sub*/) const noexcept {
  switch (index) {
    case cia::kStatusword: return statusword();
    case cia::kPositionActual: return static_cast<std::uint32_t>(position_counts());
    case cia::kVelocityActual:
      return static_cast<std::uint32_t>(scaling_.velocity_counts_per_s(sample_.velocity_rad_s));
    case cia::kTorqueActual:
      return static_cast<std::uint16_t>(scaling_.torque_permille(sample_.torque_nm));
    case cia::kModesOfOperationDisplay: return static_cast<std::uint8_t>(mode_);
    default: return 0;
  }
}

std::uint32_t EmulatedDrive::read_app(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                                      std::uint8_t& size) noexcept {
  if (sub != 0) {
    switch (index) {
      case cia::kControlword: case cia::kStatusword: case cia::kModesOfOperation:
      case cia::kModesOfOperationDisplay: case cia::kPositionActual: case cia::kVelocityActual:
      case cia::kTargetTorque: case cia::kMaxTorque: case cia::kMotorRatedTorque: case cia::kTorqueActual:
      case cia::kTargetPosition: case cia::kTargetVelocity:
        return ab::kNoSubindex;
      default: return ab::kNoObject;
    }
  }
  switch (index) {
    case cia::kControlword: value = controlword_; size = 2; return 0;
    case cia::kStatusword: value = statusword(); size = 2; return 0;
    case cia::kModesOfOperation:
    case cia::kModesOfOperationDisplay: value = static_cast<std::uint8_t>(mode_); size = 1; return 0;
    case cia::kPositionActual:
    case cia::kVelocityActual:
    case cia::kTorqueActual:
      value = tpdo_value(index, 0);
      size = index == cia::kTorqueActual ? 2 : 4;
      return 0;
    case cia::kTargetTorque: value = static_cast<std::uint16_t>(target_permille_); size = 2; return 0;
    case cia::kTargetPosition: value = static_cast<std::uint32_t>(target_position_); size = 4; return 0;
    case cia::kTargetVelocity: value = static_cast<std::uint32_t>(target_velocity_); size = 4; return 0;
    case cia::kMaxTorque: value = max_permille_; size = 2; return 0;
    case cia::kMotorRatedTorque:
      value = static_cast<std::uint32_t>(std::lround(scaling_.rated_torque_nm * 1000.0));
      size = 4;
      return 0;
    case pr::kAbortConnectionOption:
      value = static_cast<std::uint16_t>(abort_option_);
      size = 2;
      return 0;
    default: return ab::kNoObject;
  }
}

std::uint32_t EmulatedDrive::write_app(std::uint16_t index, std::uint8_t sub, std::uint32_t value,
                                       std::uint8_t /*size*/) noexcept {
  if (sub != 0) return ab::kNoSubindex;
  switch (index) {
    case cia::kControlword:
      controlword_ = static_cast<std::uint16_t>(value);
      on_controlword(controlword_);
      return 0;
    case cia::kModesOfOperation: {
      const auto m = static_cast<std::int8_t>(value);
      // The modes 0x6502 of the EDS offers and this emulation has: CST, CSV, CSP (bits 9, 8, 7),
      // homing (bit 5).
      const bool ok = (cia::is_cyclic_mode(m) || m == cia::kModeHoming) && (supported_modes_ & cia::supported_mode_bit(m)) != 0;
      if (!ok) return ab::kValueRange;
      // A defined state for a mode switch: not while the drive is enabled (its loop would jump).
      if (m != mode_ && sm_.state() == cia::State::kOperationEnabled) return ab::kDeviceState;
      mode_ = m;
      return 0;
    }
    case cia::kTargetTorque:
      target_permille_ = static_cast<std::int16_t>(static_cast<std::uint16_t>(value));
      return 0;
    case cia::kTargetPosition:
      target_position_ = static_cast<std::int32_t>(value);
      return 0;
    case cia::kTargetVelocity:
      target_velocity_ = static_cast<std::int32_t>(value);
      return 0;
    case cia::kHomingMethod: {
      // The methods this drive has (start_homing): 0 (none), 1-14, 17-30, 33-35, 37. The ones
      // CiA 402-2 reserves (15, 16, 31, 32, 36, 38-127) and vendor methods (negative) are refused
      // as a real drive refuses a value it does not support; a method it has is stored in the
      // EDS entry below (kNoObject: fall through to the stored object).
      const auto m = static_cast<std::int8_t>(static_cast<std::uint8_t>(value));
      const bool has = m >= 0 && m <= 37 && m != 15 && m != 16 && m != 31 && m != 32 && m != 36;
      return has ? ab::kNoObject : ab::kValueRange;
    }
    case cia::kMaxTorque:
      if (value > 32767) return ab::kValueRange;
      max_permille_ = static_cast<std::uint16_t>(value);
      return 0;
    case pr::kAbortConnectionOption: {
      const auto v = static_cast<std::int16_t>(static_cast<std::uint16_t>(value));
      // 0 none, 1 fault, 2 disable voltage, 3 quick stop; negative (manufacturer specific) and
      // other values are not implemented.
      if (v < 0 || v > 3) return ab::kValueRange;
      abort_option_ = v;
      return 0;
    }
    case cia::kStatusword: case cia::kModesOfOperationDisplay: case cia::kPositionActual:
    case cia::kVelocityActual: case cia::kMotorRatedTorque: case cia::kTorqueActual:
      return ab::kReadOnly;
    default: return ab::kNoObject;
  }
}

// ---------------------------------------------------------------- IMU
EmulatedImu::EmulatedImu(hal::CanTransport& bus, std::uint8_t node_id,
                         std::shared_ptr<const hal::eds::DeviceDescription> od)
    : EmulatedNode(bus, node_id, od != nullptr ? std::move(od) : hal::eds::generic_imu()) {}

void EmulatedImu::inject_fault(std::uint16_t emcy_code) noexcept {
  error_register_ = 0x81;
  send_emcy(emcy_code, error_register_);
}

bool EmulatedImu::tpdo_mappable(const co::PdoEntry& e) const noexcept {
  if (e.bits != 16) return false;
  if (e.index == pr::kImuOrientation) return e.subindex >= 1 && e.subindex <= 4;
  if (e.index == pr::kImuAngularVelocity || e.index == pr::kImuAcceleration) return e.subindex >= 1 && e.subindex <= 3;
  return false;
}

namespace {
std::uint32_t scaled16(double v, double scale) noexcept {
  const double r = std::nearbyint(v / scale);
  const double c = std::clamp(r, -32768.0, 32767.0);
  return static_cast<std::uint16_t>(static_cast<std::int16_t>(c));
}
}  // namespace

std::uint32_t EmulatedImu::tpdo_value(std::uint16_t index, std::uint8_t sub) const noexcept {
  if (sub == 0) return 0;
  if (index == pr::kImuOrientation && sub <= 4) return scaled16(sample_.orientation_wxyz[sub - 1U], pr::kImuQuaternionScale);
  if (index == pr::kImuAngularVelocity && sub <= 3) return scaled16(sample_.angular_velocity_rad_s[sub - 1U], pr::kImuGyroScale_rad_s);
  if (index == pr::kImuAcceleration && sub <= 3) return scaled16(sample_.acceleration_m_s2[sub - 1U], pr::kImuAccelScale_m_s2);
  return 0;
}

std::uint32_t EmulatedImu::read_app(std::uint16_t index, std::uint8_t sub, std::uint32_t& value,
                                    std::uint8_t& size) noexcept {
  const bool q = index == pr::kImuOrientation;
  if (!q && index != pr::kImuAngularVelocity && index != pr::kImuAcceleration) return ab::kNoObject;
  const std::uint8_t n = q ? 4 : 3;
  if (sub == 0) {
    value = n;
    size = 1;
    return 0;
  }
  if (sub > n) return ab::kNoSubindex;
  value = tpdo_value(index, sub);
  size = 2;
  return 0;
}

std::uint32_t EmulatedImu::write_app(std::uint16_t index, std::uint8_t /*sub*/, std::uint32_t /*value*/,
                                     std::uint8_t /*size*/) noexcept {
  if (index == pr::kImuOrientation || index == pr::kImuAngularVelocity || index == pr::kImuAcceleration) {
    return ab::kReadOnly;
  }
  return ab::kNoObject;
}

EmulatedGenericNode::EmulatedGenericNode(hal::CanTransport& bus, std::uint8_t node_id,
                                         std::shared_ptr<const hal::eds::DeviceDescription> od)
    : EmulatedNode(bus, node_id, std::move(od)) {}

std::uint32_t EmulatedGenericNode::read_app(std::uint16_t, std::uint8_t, std::uint32_t&, std::uint8_t&) noexcept {
  return ab::kNoObject;  // every object is a stored EDS entry
}

std::uint32_t EmulatedGenericNode::write_app(std::uint16_t, std::uint8_t, std::uint32_t, std::uint8_t) noexcept {
  return ab::kNoObject;
}

void EmulatedGenericNode::rpdo_value(std::uint16_t index, std::uint8_t sub, std::uint32_t value) noexcept {
  if (rpdo_transmission_type() == 0xFF) {
    (void)set_parameter(index, sub, value);
    return;
  }
  for (std::size_t i = 0; i < latched_count_; ++i) {
    if (latched_[i].index == index && latched_[i].sub == sub) {
      latched_[i].value = value;
      return;
    }
  }
  if (latched_count_ < latched_.size()) latched_[latched_count_++] = {index, sub, value};
}

void EmulatedGenericNode::on_sync_app(bool /*new_rpdo*/) noexcept {
  for (std::size_t i = 0; i < latched_count_; ++i) (void)set_parameter(latched_[i].index, latched_[i].sub, latched_[i].value);
  latched_count_ = 0;
}

void EmulatedGenericNode::on_rpdo_timeout() noexcept {
  error_register_ = 0x11;
  send_emcy(pr::kEmcyRpdoTimeout, error_register_);
}

void EmulatedGenericNode::inject_fault(std::uint16_t emcy_code) noexcept {
  error_register_ = 0x81;
  send_emcy(emcy_code, error_register_);
}

void EmulatedGenericNode::clear_fault() noexcept {
  error_register_ = 0;
  send_emcy(0x0000, 0);
}

}  // namespace comand::sim
