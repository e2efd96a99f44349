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
  f.data[0] = 0xC0;  // block download
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kUnsupported);
  f.data[0] = 0xE0;  // cs = 7 does not exist
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kBadValue);
  f.data[0] = 0x44;  // upload request with reserved bits set
  EXPECT_EQ(parse_sdo(f, 4, true, m), Parse::kBadValue);
  CanFrame r = make_sdo(4, {SdoMessage::Kind::kUploadResponse, 0x1000, 0, 4, 1});
  r.data[0] = 0x41;  // segmented upload response, size in bytes 4..7
  EXPECT_EQ(parse_sdo(r, 4, false, m), Parse::kOk);
  EXPECT_EQ(m.kind, SdoMessage::Kind::kInitiateUploadSegmented);
  EXPECT_EQ(m.value, 1U);
  r.data[0] = 0xA0;  // block upload
  EXPECT_EQ(parse_sdo(r, 4, false, m), Parse::kUnsupported);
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
