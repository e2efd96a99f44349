// Tests hal/canopen.*: NMT, SYNC, heartbeat, EMCY, SDO codec and client, PDO mapping helpers,
// including malformed, stale and out-of-order frames.
#include "hal/canopen.hpp"

#include <gtest/gtest.h>

#include <random>
#include <string>

#include "hal/inproc_bus.hpp"

namespace comand::hal::canopen {
namespace {

using std::chrono::nanoseconds;

TEST(CobId, PredefinedConnectionSet) {
  EXPECT_EQ(tpdo_cob_id(1, 5), 0x185U);
  EXPECT_EQ(tpdo_cob_id(2, 5), 0x285U);
  EXPECT_EQ(rpdo_cob_id(1, 5), 0x205U);
  EXPECT_EQ(rpdo_cob_id(4, 127), 0x57FU);
  EXPECT_EQ(sdo_tx_cob_id(5), 0x585U);
  EXPECT_EQ(sdo_rx_cob_id(5), 0x605U);
  EXPECT_EQ(emcy_cob_id(5), 0x085U);
  EXPECT_EQ(heartbeat_cob_id(5), 0x705U);
  EXPECT_FALSE(is_valid_node_id(0));
  EXPECT_FALSE(is_valid_node_id(128));
}

TEST(Nmt, RoundTripAndRejectsMalformed) {
  NmtCommand c{};
  std::uint8_t node = 0;
  CanFrame f = make_nmt(NmtCommand::kResetCommunication, 7);
  EXPECT_EQ(f.id, 0U);
  ASSERT_EQ(parse_nmt(f, c, node), Parse::kOk);
  EXPECT_EQ(c, NmtCommand::kResetCommunication);
  EXPECT_EQ(node, 7);
  f.len = 1;
  EXPECT_EQ(parse_nmt(f, c, node), Parse::kBadLength);
  f = make_nmt(NmtCommand::kStart, 0);
  f.data[0] = 0x03;
  EXPECT_EQ(parse_nmt(f, c, node), Parse::kBadValue);
  f = make_nmt(NmtCommand::kStart, 0);
  f.data[1] = 200;
  EXPECT_EQ(parse_nmt(f, c, node), Parse::kBadValue);
  f = make_nmt(NmtCommand::kStart, 0);
  f.id = 1;
  EXPECT_EQ(parse_nmt(f, c, node), Parse::kWrongId);
}

TEST(Sync, CounterOptionalAndRange) {
  std::uint8_t c = 99;
  ASSERT_EQ(parse_sync(make_sync(0), c), Parse::kOk);
  EXPECT_EQ(c, 0);
  EXPECT_EQ(make_sync(0).len, 0);
  ASSERT_EQ(parse_sync(make_sync(240), c), Parse::kOk);
  EXPECT_EQ(c, 240);
  CanFrame f = make_sync(5);
  f.data[0] = 241;
  EXPECT_EQ(parse_sync(f, c), Parse::kBadValue);
  f.len = 2;
  EXPECT_EQ(parse_sync(f, c), Parse::kBadLength);  // CiA 301: unexpected SYNC length
  f = make_sync(1);
  f.flags = CanFrame::kFd;
  EXPECT_EQ(parse_sync(f, c), Parse::kWrongId);
}

TEST(Heartbeat, StatesAndToggleBit) {
  std::uint8_t node = 0;
  NmtState s{};
  ASSERT_EQ(parse_heartbeat(make_heartbeat(12, NmtState::kOperational), node, s), Parse::kOk);
  EXPECT_EQ(node, 12);
  EXPECT_EQ(s, NmtState::kOperational);
  CanFrame f = make_heartbeat(12, NmtState::kPreOperational);
  f.data[0] |= 0x80;  // node-guarding toggle bit is ignored
  ASSERT_EQ(parse_heartbeat(f, node, s), Parse::kOk);
  EXPECT_EQ(s, NmtState::kPreOperational);
  f.data[0] = 0x06;
  EXPECT_EQ(parse_heartbeat(f, node, s), Parse::kBadValue);
  f = make_heartbeat(12, NmtState::kBootUp);
  f.len = 0;
  EXPECT_EQ(parse_heartbeat(f, node, s), Parse::kBadLength);
  f.id = 0x700;
  EXPECT_EQ(parse_heartbeat(f, node, s), Parse::kWrongId);
}

TEST(Emcy, RoundTripAndText) {
  Emcy e{0x8250, 0x11, {1, 2, 3, 4, 5}};
  std::uint8_t node = 0;
  Emcy d;
  ASSERT_EQ(parse_emcy(make_emcy(9, e), node, d), Parse::kOk);
  EXPECT_EQ(node, 9);
  EXPECT_EQ(d.error_code, 0x8250);
  EXPECT_EQ(d.error_register, 0x11);
  EXPECT_EQ(d.vendor[4], 5);
  EXPECT_STREQ(emcy_code_text(0x8250), "RPDO timeout");
  EXPECT_STREQ(emcy_code_text(0x2310), "continuous over-current");
  EXPECT_STREQ(emcy_code_text(0x2311), "continuous over-current");  // falls back to class
  EXPECT_STREQ(emcy_code_text(0x4399), "temperature");
  EXPECT_STREQ(emcy_code_text(0xFF42), "device specific");
  char buf[160];
  format_emcy(d, buf);
  EXPECT_EQ(std::string(buf), "0x8250 RPDO timeout [register 0x11: generic, communication]");
  char tiny[8];
  EXPECT_EQ(format_emcy(d, tiny), 7U);  // truncated, terminated
  EXPECT_EQ(std::string(tiny), "0x8250 ");
  CanFrame f = make_emcy(9, e);
  f.len = 7;
  EXPECT_EQ(parse_emcy(f, node, d), Parse::kBadLength);
  f.id = 0x080;  // that is SYNC
  EXPECT_EQ(parse_emcy(f, node, d), Parse::kWrongId);
}

TEST(Sdo, ExpeditedCommandBytesPerCiA301) {
  EXPECT_EQ(make_sdo(3, {SdoMessage::Kind::kDownloadRequest, 0x6060, 0, 1, 10}).data[0], 0x2F);
  EXPECT_EQ(make_sdo(3, {SdoMessage::Kind::kDownloadRequest, 0x6040, 0, 2, 6}).data[0], 0x2B);
  EXPECT_EQ(make_sdo(3, {SdoMessage::Kind::kDownloadRequest, 0x1800, 1, 4, 0x183}).data[0], 0x23);
  EXPECT_EQ(make_sdo(3, {SdoMessage::Kind::kUploadRequest, 0x1000, 0, 0, 0}).data[0], 0x40);
  EXPECT_EQ(make_sdo(3, {SdoMessage::Kind::kUploadResponse, 0x1000, 0, 4, 1}).data[0], 0x43);
  EXPECT_EQ(make_sdo(3, {SdoMessage::Kind::kUploadResponse, 0x6061, 0, 1, 10}).data[0], 0x4F);
  EXPECT_EQ(make_sdo(3, {SdoMessage::Kind::kDownloadAck, 0x1000, 0, 0, 0}).data[0], 0x60);
  const CanFrame f = make_sdo(3, {SdoMessage::Kind::kDownloadRequest, 0x1A00, 2, 4, 0x60640020});
  EXPECT_EQ(f.id, 0x603U);
  EXPECT_EQ(f.data[1], 0x00);
  EXPECT_EQ(f.data[2], 0x1A);
  EXPECT_EQ(f.data[3], 2);
  EXPECT_EQ(f.data[4], 0x20);
  EXPECT_EQ(f.data[7], 0x60);
  EXPECT_EQ(make_sdo(3, {SdoMessage::Kind::kAbort, 0x1000, 0, 0, 0x06020000}).data[6], 0x02);
}

TEST(Sdo, SeededRandomRoundTrip) {
  std::mt19937 rng(1234);
  for (int i = 0; i < 2000; ++i) {
    SdoMessage m;
    m.kind = static_cast<SdoMessage::Kind>(rng() % 5);
    m.index = static_cast<std::uint16_t>(rng());
    m.subindex = static_cast<std::uint8_t>(rng());
    m.size = static_cast<std::uint8_t>(1 + rng() % 4);
    m.value = static_cast<std::uint32_t>(rng());
    const bool abort_to_server = (rng() & 1) != 0;
    const bool to_server = m.kind == SdoMessage::Kind::kDownloadRequest ||
                           m.kind == SdoMessage::Kind::kUploadRequest ||
                           (m.kind == SdoMessage::Kind::kAbort && abort_to_server);
    const std::uint8_t node = static_cast<std::uint8_t>(1 + rng() % 127);
    SdoMessage d;
    ASSERT_EQ(parse_sdo(make_sdo(node, m, abort_to_server), node, to_server, d), Parse::kOk);
    EXPECT_EQ(d.kind, m.kind);
    EXPECT_EQ(d.index, m.index);
    EXPECT_EQ(d.subindex, m.subindex);
    if (m.kind == SdoMessage::Kind::kDownloadRequest || m.kind == SdoMessage::Kind::kUploadResponse) {
      EXPECT_EQ(d.size, m.size);
      const std::uint32_t mask = m.size == 4 ? 0xFFFFFFFFU : (1U << (8 * m.size)) - 1U;
      EXPECT_EQ(d.value, m.value & mask);
    } else if (m.kind == SdoMessage::Kind::kAbort) {
      EXPECT_EQ(d.value, m.value);
    }
    // The wrong direction or node never parses.
    EXPECT_EQ(parse_sdo(make_sdo(node, m, abort_to_server), node, !to_server, d), Parse::kWrongId);
  }
}

TEST(Sdo, MalformedAndUnsupportedTransfers) {
  SdoMessage m;
  CanFrame f = make_sdo(4, {SdoMessage::Kind::kUploadRequest, 0x1000, 0, 0, 0});
  f.len = 7;
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kBadLength);
  f.len = 8;
  f.data[0] = 0x21;  // segmented download initiate, size given
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kOk);
  EXPECT_EQ(m.kind, SdoMessage::Kind::kInitiateDownloadSegmented);
  f.data[0] = 0x25;  // n without e
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kBadValue);
  f.data[0] = 0xC0;  // block download initiate, size not indicated
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kOk);
  EXPECT_EQ(m.kind, SdoMessage::Kind::kBlockDownloadInitiate);
  EXPECT_FALSE(m.size_known);
  f.data[0] = 0xC8;  // block download initiate with a reserved bit
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kBadValue);
  f.data[0] = 0xE0;  // cs = 7 does not exist
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kBadValue);
  f.data[0] = 0x44;  // upload request with reserved bits set
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kBadValue);
  CanFrame r = make_sdo(4, {SdoMessage::Kind::kUploadResponse, 0x1000, 0, 4, 1});
  r.data[0] = 0x41;  // segmented upload response, size in bytes 4..7
  EXPECT_EQ(parse_sdo(r, 4, false, m), Parse::kOk);
  EXPECT_EQ(m.kind, SdoMessage::Kind::kInitiateUploadSegmented);
  EXPECT_EQ(m.value, 1U);
  r.data[0] = 0xA0;  // block download response, blksize 1 in byte 4
  EXPECT_EQ(parse_sdo(r, 4, false, m), Parse::kOk);
  EXPECT_EQ(m.kind, SdoMessage::Kind::kBlockDownloadResponse);
  EXPECT_EQ(m.blksize, 1);
  r.data[4] = 0;  // blksize 0 is invalid
  EXPECT_EQ(parse_sdo(r, 4, false, m), Parse::kBadValue);
  r.data[4] = 128;
  EXPECT_EQ(parse_sdo(r, 4, false, m), Parse::kBadValue);
  r.data[0] = 0xA3;  // ss = 3 exists only client -> server (start upload)
  EXPECT_EQ(parse_sdo(r, 4, false, m), Parse::kBadValue);
  r.data[0] = 0x2F;  // download segment ack with reserved bits
  EXPECT_EQ(parse_sdo(r, 4, false, m), Parse::kBadValue);
  EXPECT_STREQ(sdo_abort_text(0x06020000), "object does not exist in the object dictionary");
  EXPECT_STREQ(sdo_abort_text(0x12345678), "unknown abort code");
}

TEST(Sdo, SegmentsRoundTrip) {
  // CiA 301 §7.2.4.3.3: a segment carries 7 data bytes, n = bytes without data, c = last, t = toggle.
  SdoMessage seg;
  seg.kind = SdoMessage::Kind::kUploadSegment;
  seg.toggle = true;
  seg.last = true;
  seg.segment_len = 3;
  seg.segment = {'a', 'b', 'c', 0, 0, 0, 0};
  const CanFrame f = make_sdo(6, seg);
  EXPECT_EQ(f.id, 0x586U);
  EXPECT_EQ(f.data[0], 0x10 | (4 << 1) | 1);
  SdoMessage d;
  ASSERT_EQ(parse_sdo(f, 6, false, d), Parse::kOk);
  EXPECT_EQ(d.kind, SdoMessage::Kind::kUploadSegment);
  EXPECT_TRUE(d.toggle);
  EXPECT_TRUE(d.last);
  EXPECT_EQ(d.segment_len, 3);
  EXPECT_EQ(d.segment[2], 'c');
  SdoMessage req;
  req.kind = SdoMessage::Kind::kUploadSegmentRequest;
  req.toggle = true;
  const CanFrame q = make_sdo(6, req);
  EXPECT_EQ(q.id, 0x606U);
  EXPECT_EQ(q.data[0], 0x70);
  ASSERT_EQ(parse_sdo(q, 6, true, d), Parse::kOk);
  EXPECT_EQ(d.kind, SdoMessage::Kind::kUploadSegmentRequest);
  EXPECT_TRUE(d.toggle);
  SdoMessage dl;
  dl.kind = SdoMessage::Kind::kDownloadSegment;
  dl.segment_len = 7;
  const CanFrame g = make_sdo(6, dl);
  EXPECT_EQ(g.data[0], 0x00);
  ASSERT_EQ(parse_sdo(g, 6, true, d), Parse::kOk);
  EXPECT_EQ(d.kind, SdoMessage::Kind::kDownloadSegment);
  EXPECT_FALSE(d.last);
  EXPECT_EQ(d.segment_len, 7);
}

TEST(SdoBlock, CrcIsCrc16Ccitt) {
  const std::string check = "123456789";
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(check.data()), check.size());
  EXPECT_EQ(sdo_block_crc(bytes), 0x31C3);  // the CRC-16/XMODEM check value
  EXPECT_EQ(sdo_block_crc(bytes.subspan(4), sdo_block_crc(bytes.first(4))), 0x31C3);  // incremental
  EXPECT_EQ(sdo_block_crc({}), 0);
}

TEST(SdoBlock, CommandBytesPerCiA301AndRoundTrip) {
  using K = SdoMessage::Kind;
  struct Case {
    SdoMessage m;
    std::uint8_t b0;
  };
  auto with = [](K k, auto set) {
    SdoMessage m{k, 0x1008, 0, 0, 0};
    set(m);
    return m;
  };
  const Case cases[] = {
      {with(K::kBlockDownloadInitiate, [](SdoMessage& m) { m.crc = true; m.size_known = true; m.value = 42; }), 0xC6},
      {with(K::kBlockDownloadResponse, [](SdoMessage& m) { m.crc = true; m.blksize = 127; }), 0xA4},
      {with(K::kBlockDownloadSegment, [](SdoMessage& m) { m.seqno = 5; m.last = true; m.segment = {1, 2, 3, 4, 5, 6, 7}; }), 0x85},
      {with(K::kBlockDownloadAck, [](SdoMessage& m) { m.seqno = 4; m.blksize = 10; }), 0xA2},
      {with(K::kBlockDownloadEnd, [](SdoMessage& m) { m.unused = 3; m.crc16 = 0xBEEF; }), 0xCD},
      {with(K::kBlockDownloadEndResponse, [](SdoMessage&) {}), 0xA1},
      {with(K::kBlockUploadInitiate, [](SdoMessage& m) { m.crc = true; m.blksize = 16; m.pst = 4; }), 0xA4},
      {with(K::kBlockUploadResponse, [](SdoMessage& m) { m.size_known = true; m.value = 34; }), 0xC2},
      {with(K::kBlockUploadStart, [](SdoMessage&) {}), 0xA3},
      {with(K::kBlockUploadSegment, [](SdoMessage& m) { m.seqno = 127; m.segment = {9, 9, 9, 9, 9, 9, 9}; }), 0x7F},
      {with(K::kBlockUploadAck, [](SdoMessage& m) { m.seqno = 0; m.blksize = 1; }), 0xA2},
      {with(K::kBlockUploadEnd, [](SdoMessage& m) { m.unused = 6; m.crc16 = 0x1234; }), 0xD9},
      {with(K::kBlockUploadEndResponse, [](SdoMessage&) {}), 0xA1},
  };
  for (const Case& c : cases) {
    const CanFrame f = make_sdo(7, c.m);
    SCOPED_TRACE(static_cast<int>(c.m.kind));
    EXPECT_EQ(f.id, c.m.to_server() ? 0x607U : 0x587U);
    EXPECT_EQ(f.len, 8);
    EXPECT_EQ(f.data[0], c.b0);
    SdoMessage d;
    const bool segment = c.m.kind == K::kBlockDownloadSegment || c.m.kind == K::kBlockUploadSegment;
    ASSERT_EQ(segment ? parse_sdo_block_segment(f, 7, c.m.to_server(), d) : parse_sdo(f, 7, c.m.to_server(), d), Parse::kOk);
    EXPECT_EQ(d.kind, c.m.kind);
    EXPECT_EQ(d.crc, c.m.crc);
    EXPECT_EQ(d.seqno, c.m.seqno);
    EXPECT_EQ(d.last, c.m.last);
    EXPECT_EQ(d.unused, c.m.unused);
    EXPECT_EQ(d.crc16, c.m.crc16);
    if (segment) {
      EXPECT_EQ(d.segment, c.m.segment);
    }
    if (c.m.kind == K::kBlockDownloadInitiate || c.m.kind == K::kBlockUploadResponse ||
        c.m.kind == K::kBlockUploadInitiate || c.m.kind == K::kBlockDownloadResponse) {
      EXPECT_EQ(d.index, 0x1008);
      EXPECT_EQ(d.value, c.m.value);
      EXPECT_EQ(d.blksize, c.m.blksize);
      EXPECT_EQ(d.pst, c.m.pst);
    }
    if (c.m.kind == K::kBlockDownloadAck || c.m.kind == K::kBlockUploadAck) {
      EXPECT_EQ(d.blksize, c.m.blksize);
    }
  }
  // Segment 0 does not exist; an abort inside a sub-block is still an abort.
  SdoMessage d;
  CanFrame zero = make_sdo(7, with(K::kBlockUploadSegment, [](SdoMessage& m) { m.seqno = 0; }));
  EXPECT_EQ(parse_sdo_block_segment(zero, 7, false, d), Parse::kBadValue);
  const CanFrame ab = make_sdo(7, {K::kAbort, 0x1008, 0, 0, sdo_abort::kCrcError}, true);
  ASSERT_EQ(parse_sdo_block_segment(ab, 7, true, d), Parse::kOk);
  EXPECT_EQ(d.kind, K::kAbort);
  EXPECT_EQ(d.value, sdo_abort::kCrcError);
  EXPECT_STREQ(sdo_abort_text(sdo_abort::kCrcError), "CRC error (block mode only)");
  // End with 7 unused bytes and an ack with an invalid block size are malformed.
  CanFrame end = make_sdo(7, with(K::kBlockUploadEnd, [](SdoMessage&) {}));
  end.data[0] = 0xC1 | (7 << 2);
  EXPECT_EQ(parse_sdo(end, 7, false, d), Parse::kBadValue);
  CanFrame ack = make_sdo(7, with(K::kBlockUploadAck, [](SdoMessage& m) { m.blksize = 1; }));
  ack.data[2] = 0;
  EXPECT_EQ(parse_sdo(ack, 7, true, d), Parse::kBadValue);
}

class SdoClientTest : public ::testing::Test {
 protected:
  InprocBus bus;
  std::unique_ptr<InprocEndpoint> master = bus.open();
  std::unique_ptr<InprocEndpoint> server = bus.open();
  SdoClient client{*master, 5, 10'000'000};

  SdoMessage server_receive() {
    CanFrame f;
    EXPECT_EQ(server->receive(f, nanoseconds(0)), CanStatus::kOk);
    SdoMessage m;
    EXPECT_EQ(parse_sdo(f, 5, true, m), Parse::kOk);
    return m;
  }
  void reply(const SdoMessage& m) {
    CanFrame f = make_sdo(5, m);
    ASSERT_EQ(server->send(f), CanStatus::kOk);
    CanFrame in;
    ASSERT_EQ(master->receive(in, nanoseconds(0)), CanStatus::kOk);
    EXPECT_TRUE(client.on_frame(in));
  }
};

TEST_F(SdoClientTest, UploadCompletesWithValueAndSize) {
  ASSERT_EQ(client.start_upload(0x1000, 0, 0), SdoClient::Status::kBusy);
  const SdoMessage req = server_receive();
  EXPECT_EQ(req.kind, SdoMessage::Kind::kUploadRequest);
  EXPECT_EQ(req.index, 0x1000);
  EXPECT_EQ(client.start_upload(0x1001, 0, 0), SdoClient::Status::kBusy);  // one at a time
  reply({SdoMessage::Kind::kUploadResponse, 0x1000, 0, 4, 0x00020192});
  EXPECT_EQ(client.poll(1), SdoClient::Status::kDone);
  EXPECT_EQ(client.value(), 0x00020192U);
  EXPECT_EQ(client.value_size(), 4);
}

TEST_F(SdoClientTest, DownloadAbortCarriesTheCode) {
  ASSERT_EQ(client.start_download(0x6060, 0, 10, 1, 0), SdoClient::Status::kBusy);
  const SdoMessage req = server_receive();
  EXPECT_EQ(req.size, 1);
  EXPECT_EQ(req.value, 10U);
  reply({SdoMessage::Kind::kAbort, 0x6060, 0, 0, sdo_abort::kValueRange});
  EXPECT_EQ(client.status(), SdoClient::Status::kAborted);
  EXPECT_EQ(client.abort_code(), sdo_abort::kValueRange);
}

TEST_F(SdoClientTest, TimeoutSendsAbortToTheServer) {
  ASSERT_EQ(client.start_download(0x1017, 0, 100, 2, 1000), SdoClient::Status::kBusy);
  (void)server_receive();
  EXPECT_EQ(client.poll(1000 + 9'999'999), SdoClient::Status::kBusy);
  EXPECT_EQ(client.poll(1000 + 10'000'000), SdoClient::Status::kTimeout);
  const SdoMessage abort = server_receive();
  EXPECT_EQ(abort.kind, SdoMessage::Kind::kAbort);
  EXPECT_EQ(abort.value, sdo_abort::kTimeout);
  EXPECT_EQ(abort.index, 0x1017);
  // A late reply after the timeout is ignored.
  reply({SdoMessage::Kind::kDownloadAck, 0x1017, 0, 0, 0});
  EXPECT_EQ(client.status(), SdoClient::Status::kTimeout);
}

TEST_F(SdoClientTest, StaleReplyIsIgnoredAndWrongKindIsAProtocolError) {
  ASSERT_EQ(client.start_upload(0x6061, 0, 0), SdoClient::Status::kBusy);
  (void)server_receive();
  reply({SdoMessage::Kind::kUploadResponse, 0x6041, 0, 2, 0x237});  // out of order: other object
  EXPECT_EQ(client.status(), SdoClient::Status::kBusy);
  reply({SdoMessage::Kind::kDownloadAck, 0x6061, 0, 0, 0});  // wrong kind for an upload
  EXPECT_EQ(client.status(), SdoClient::Status::kProtocolError);
  const SdoMessage abort = server_receive();
  EXPECT_EQ(abort.kind, SdoMessage::Kind::kAbort);
  EXPECT_EQ(abort.value, sdo_abort::kBadCommand);
}

TEST_F(SdoClientTest, MalformedReplyIsAProtocolErrorAndOtherIdsAreNotConsumed) {
  ASSERT_EQ(client.start_upload(0x6061, 0, 0), SdoClient::Status::kBusy);
  (void)server_receive();
  CanFrame bad = make_sdo(5, {SdoMessage::Kind::kUploadResponse, 0x6061, 0, 1, 10});
  bad.len = 3;
  EXPECT_TRUE(client.on_frame(bad));
  EXPECT_EQ(client.status(), SdoClient::Status::kProtocolError);
  CanFrame other = make_sdo(6, {SdoMessage::Kind::kUploadResponse, 0x6061, 0, 1, 10});
  EXPECT_FALSE(client.on_frame(other));
}

TEST_F(SdoClientTest, BlockUploadFollowsAServerThatAnswersExpedited) {
  // CiA 301: a server may answer a block upload initiate with an expedited/segmented upload.
  ASSERT_EQ(client.start_block_upload(0x1017, 0, 0), SdoClient::Status::kBusy);
  const SdoMessage req = server_receive();
  EXPECT_EQ(req.kind, SdoMessage::Kind::kBlockUploadInitiate);
  EXPECT_TRUE(req.crc);
  EXPECT_EQ(req.blksize, kSdoMaxBlockSize);
  reply({SdoMessage::Kind::kUploadResponse, 0x1017, 0, 2, 100});
  EXPECT_EQ(client.status(), SdoClient::Status::kDone);
  EXPECT_EQ(client.value(), 100U);
}

TEST_F(SdoClientTest, BlockUploadWithAWrongCrcAborts) {
  ASSERT_EQ(client.start_block_upload(0x1008, 0, 0, 4), SdoClient::Status::kBusy);
  (void)server_receive();
  SdoMessage r{SdoMessage::Kind::kBlockUploadResponse, 0x1008, 0, 0, 9};
  r.crc = true;
  r.size_known = true;
  reply(r);
  EXPECT_EQ(server_receive().kind, SdoMessage::Kind::kBlockUploadStart);
  const std::string text = "abcdefghi";  // 9 bytes: segments 1 (7) and 2 (2, last)
  for (std::uint8_t seq = 1; seq <= 2; ++seq) {
    SdoMessage seg{SdoMessage::Kind::kBlockUploadSegment, 0, 0, 0, 0};
    seg.seqno = seq;
    seg.last = seq == 2;
    for (std::size_t i = 0; i < 7 && (seq - 1U) * 7 + i < text.size(); ++i) seg.segment[i] = static_cast<std::uint8_t>(text[(seq - 1U) * 7 + i]);
    reply(seg);
  }
  CanFrame f;
  ASSERT_EQ(server->receive(f, nanoseconds(0)), CanStatus::kOk);  // the ack
  SdoMessage ack;
  ASSERT_EQ(parse_sdo(f, 5, true, ack), Parse::kOk);
  EXPECT_EQ(ack.kind, SdoMessage::Kind::kBlockUploadAck);
  EXPECT_EQ(ack.seqno, 2);
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(text.data()), text.size());
  SdoMessage end{SdoMessage::Kind::kBlockUploadEnd, 0, 0, 0, 0};
  end.unused = 5;
  end.crc16 = static_cast<std::uint16_t>(sdo_block_crc(bytes) ^ 1U);
  reply(end);
  EXPECT_EQ(client.status(), SdoClient::Status::kProtocolError);
  EXPECT_EQ(client.abort_code(), sdo_abort::kCrcError);
  const SdoMessage abort = server_receive();
  EXPECT_EQ(abort.kind, SdoMessage::Kind::kAbort);
  EXPECT_EQ(abort.value, sdo_abort::kCrcError);
  EXPECT_EQ(abort.index, 0x1008);
}

TEST_F(SdoClientTest, BlockDownloadAckBeyondTheSubBlockIsAnInvalidSequence) {
  const std::uint8_t data[10] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  ASSERT_EQ(client.start_block_download(0x1008, 0, data, 0), SdoClient::Status::kBusy);
  const SdoMessage req = server_receive();
  EXPECT_EQ(req.kind, SdoMessage::Kind::kBlockDownloadInitiate);
  EXPECT_TRUE(req.size_known);
  EXPECT_EQ(req.value, 10U);
  SdoMessage r{SdoMessage::Kind::kBlockDownloadResponse, 0x1008, 0, 0, 0};
  r.blksize = 127;
  reply(r);
  CanFrame f;
  int segments = 0;
  while (server->receive(f, nanoseconds(0)) == CanStatus::kOk) {
    SdoMessage seg;
    ASSERT_EQ(parse_sdo_block_segment(f, 5, true, seg), Parse::kOk);
    EXPECT_EQ(seg.seqno, ++segments);
    EXPECT_EQ(seg.last, segments == 2);
  }
  EXPECT_EQ(segments, 2);
  SdoMessage ack{SdoMessage::Kind::kBlockDownloadAck, 0, 0, 0, 0};
  ack.seqno = 3;  // only 2 were sent
  ack.blksize = 127;
  reply(ack);
  EXPECT_EQ(client.status(), SdoClient::Status::kProtocolError);
  EXPECT_EQ(client.abort_code(), sdo_abort::kInvalidSequence);
  EXPECT_EQ(client.start_block_download(0x1008, 0, std::span<const std::uint8_t>{}, 0), SdoClient::Status::kProtocolError);
}

TEST(Pdo, MappingEntryEncodingAndOffsets) {
  const PdoEntry e{0x6064, 0, 32};
  EXPECT_EQ(e.encode(), 0x60640020U);
  EXPECT_EQ(PdoEntry::decode(0x60770010U), (PdoEntry{0x6077, 0, 16}));
  PdoMapping m;
  m.entries[0] = {0x6041, 0, 16};
  m.entries[1] = {0x6064, 0, 32};
  m.entries[2] = {0x606C, 0, 32};
  m.entries[3] = {0x6077, 0, 16};
  m.count = 4;
  EXPECT_EQ(m.byte_size(), 12);
  EXPECT_EQ(m.offset_of(0x6041), 0);
  EXPECT_EQ(m.offset_of(0x6064), 2);
  EXPECT_EQ(m.offset_of(0x606C), 6);
  EXPECT_EQ(m.offset_of(0x6077), 10);
  EXPECT_EQ(m.offset_of(0x6071), -1);
  std::array<std::uint8_t, 12> buf{};
  write_le(buf, 2, 4, 0xDEADBEEF);
  EXPECT_EQ(buf[2], 0xEF);
  EXPECT_EQ(read_le(buf, 2, 4), 0xDEADBEEFU);
  EXPECT_EQ(read_le(buf, 10, 4), 0U);  // reading past the end stops at the end
}

}  // namespace
}  // namespace comand::hal::canopen
