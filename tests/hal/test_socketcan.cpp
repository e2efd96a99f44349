// Tests hal/socketcan.*: error-frame decoding everywhere; real sockets on vcan0 where the kernel
// has CAN (natively, or inside the VM of tests/hal/extra.cmake). Skips with a message otherwise.
#include "hal/socketcan.hpp"

#include "hal/can_log.hpp"
#include "hal/can_wait.hpp"
#include "hal/inproc_bus.hpp"

#include <linux/can.h>
#include <linux/can/error.h>
#include <net/if.h>

#include <gtest/gtest.h>

#include "tests/support/alloc_counter.hpp"

namespace comand::hal {
namespace {

using std::chrono::milliseconds;
using std::chrono::nanoseconds;

TEST(SocketCanErrorFrame, DecodesBusOffPassiveRestartAndOverflow) {
  std::array<std::uint8_t, 8> d{};
  std::array<CanBusEvent, 8> ev{};
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_BUSOFF, d, ev), 1U);
  EXPECT_EQ(ev[0].kind, CanBusEvent::Kind::kBusOff);
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_RESTARTED, d, ev), 1U);
  EXPECT_EQ(ev[0].kind, CanBusEvent::Kind::kRestarted);
  d[1] = CAN_ERR_CRTL_TX_PASSIVE;
  ASSERT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, d, ev), 1U);
  EXPECT_EQ(ev[0].kind, CanBusEvent::Kind::kErrorPassive);
  d[1] = CAN_ERR_CRTL_RX_WARNING;
  ASSERT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, d, ev), 1U);
  EXPECT_EQ(ev[0].kind, CanBusEvent::Kind::kErrorWarning);
  d[1] = CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_ACTIVE;
  ASSERT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_CRTL, d, ev), 2U);
  EXPECT_EQ(ev[0].kind, CanBusEvent::Kind::kRxOverflow);
  EXPECT_EQ(ev[1].kind, CanBusEvent::Kind::kBackToActive);
  d = {};
  d[2] = CAN_ERR_PROT_STUFF;
  ASSERT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_PROT | CAN_ERR_BUSOFF, d, ev), 2U);
  EXPECT_EQ(ev[0].kind, CanBusEvent::Kind::kProtocolError);
  EXPECT_EQ((ev[0].detail >> 16) & 0xFF, CAN_ERR_PROT_STUFF);
  EXPECT_EQ(ev[1].kind, CanBusEvent::Kind::kBusOff);
  // A small output span is never overrun.
  std::array<CanBusEvent, 1> one{};
  EXPECT_EQ(decode_error_frame(CAN_ERR_FLAG | CAN_ERR_PROT | CAN_ERR_BUSOFF, d, one), 1U);
}

TEST(SocketCan, OpenFailureNamesTheInterface) {
  try {
    SocketCanTransport t({.interface = "nocan_if_xyz"});
    FAIL() << "opening a missing interface must throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nocan_if_xyz"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SocketCanTransport({.interface = ""}), std::runtime_error);
}

// Real sockets: needs AF_CAN and an interface vcan0 (COMAND_VCAN overrides the name).
class SocketCanVcan : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!SocketCanTransport::kernel_supports_can()) {
      GTEST_SKIP() << "kernel has no AF_CAN support here (the VM test covers SocketCAN)";
    }
    const char* env = std::getenv("COMAND_VCAN");
    iface_ = env != nullptr ? env : "vcan0";
    if (if_nametoindex(iface_.c_str()) == 0) GTEST_SKIP() << "no interface " << iface_;
  }
  std::string iface_;
};

TEST_F(SocketCanVcan, ClassicAndFdRoundTripWithFiltersAndTimestamps) {
  SocketCanTransport tx({.interface = iface_, .fd = true});
  SocketCanTransport rx({.interface = iface_, .fd = true});
  SocketCanTransport classic({.interface = iface_, .fd = false});
  const CanFilter f[] = {{0x180, 0x780, false}};
  ASSERT_EQ(rx.set_filters(f), CanStatus::kOk);
  CanFrame out;
  while (rx.receive(out, nanoseconds(0)) == CanStatus::kOk) {
  }
  while (classic.receive(out, nanoseconds(0)) == CanStatus::kOk) {
  }
  CanFrame a;
  a.id = 0x181;
  a.len = 8;
  for (int i = 0; i < 8; ++i) a.data[i] = static_cast<std::uint8_t>(0xA0 + i);
  CanFrame skip = a;
  skip.id = 0x201;
  CanFrame fd;
  fd.id = 0x182;
  fd.len = 12;
  fd.flags = CanFrame::kFd | CanFrame::kBrs;
  fd.data[11] = 0x5A;
  ASSERT_EQ(tx.send(skip), CanStatus::kOk);
  ASSERT_EQ(tx.send(a), CanStatus::kOk);
  ASSERT_EQ(tx.send(fd), CanStatus::kOk);
  ASSERT_EQ(rx.receive(out, milliseconds(1000)), CanStatus::kOk);
  EXPECT_EQ(out.id, 0x181U);
  EXPECT_EQ(out.len, 8);
  EXPECT_EQ(out.data[7], 0xA7);
  EXPECT_FALSE(out.is_fd());
  ASSERT_EQ(rx.receive(out, milliseconds(1000)), CanStatus::kOk);
  EXPECT_EQ(out.id, 0x182U);
  EXPECT_TRUE(out.is_fd());
  EXPECT_EQ(out.flags & CanFrame::kBrs, CanFrame::kBrs);
  EXPECT_EQ(out.len, 12);
  EXPECT_EQ(out.data[11], 0x5A);
  EXPECT_EQ(rx.receive(out, milliseconds(20)), CanStatus::kTimeout);
  // The classic socket saw both classic frames (no filter) and not the FD frame.
  ASSERT_EQ(classic.receive(out, milliseconds(1000)), CanStatus::kOk);
  EXPECT_EQ(out.id, 0x201U);
  ASSERT_EQ(classic.receive(out, milliseconds(1000)), CanStatus::kOk);
  EXPECT_EQ(out.id, 0x181U);
  EXPECT_EQ(classic.receive(out, milliseconds(20)), CanStatus::kTimeout);
  EXPECT_EQ(classic.send(fd), CanStatus::kInvalidFrame);
  EXPECT_EQ(tx.counters().tx_frames, 3U);
}

TEST_F(SocketCanVcan, ReceiveOverflowIsCountedThroughSoRxqOvfl) {
  SocketCanTransport tx({.interface = iface_, .fd = true});
  SocketCanTransport rx({.interface = iface_, .fd = true, .receive_buffer_bytes = 1});
  CanFrame f;
  f.id = 0x123;
  f.len = 8;
  int sent = 0;
  for (int i = 0; i < 2000; ++i) {
    if (tx.send(f) == CanStatus::kOk) ++sent;
  }
  ASSERT_GT(sent, 100);
  CanFrame out;
  int got = 0;
  while (rx.receive(out, milliseconds(50)) == CanStatus::kOk) ++got;
  EXPECT_GT(got, 0);
  EXPECT_LT(got, sent);
  // The kernel reports its drop counter with the next frame queued after the drops.
  ASSERT_EQ(tx.send(f), CanStatus::kOk);
  ASSERT_EQ(rx.receive(out, milliseconds(1000)), CanStatus::kOk);
  EXPECT_EQ(rx.counters().rx_dropped, static_cast<std::uint64_t>(sent - got));
  CanBusEvent ev;
  ASSERT_TRUE(rx.poll_event(ev));
  EXPECT_EQ(ev.kind, CanBusEvent::Kind::kRxOverflow);
}

TEST_F(SocketCanVcan, CycleSendReceiveDoesNotAllocate) {
  SocketCanTransport tx({.interface = iface_, .fd = true});
  SocketCanTransport rx({.interface = iface_, .fd = true});
  CanFrame f;
  f.id = 0x181;
  f.len = 8;
  CanFrame out;
  comand::test::AllocationCounter counter;
  int got = 0;
  for (int i = 0; i < 200; ++i) {
    if (tx.send(f) == CanStatus::kOk && rx.receive(out, milliseconds(100)) == CanStatus::kOk) ++got;
  }
  EXPECT_EQ(counter.count(), 0U);
  EXPECT_EQ(got, 200);
}

// One ppoll over many buses (hal/can_wait.*) and the recvmmsg batch behind receive().
TEST_F(SocketCanVcan, WaitSetReportsTheBusesWithFramesAndReadsComeInBatchesInOrder) {
  const std::string other = iface_ == "vcan0" ? "vcan1" : "vcan0";
  if (if_nametoindex(other.c_str()) == 0) GTEST_SKIP() << "no second interface " << other;
  SocketCanTransport tx0({.interface = iface_});
  SocketCanTransport tx1({.interface = other});
  SocketCanTransport rx0({.interface = iface_});
  SocketCanTransport rx1({.interface = other});
  CanLog log("/tmp/comand_waitset_test.log", nullptr);
  LoggingTransport logged1(rx1, &log, other);  // the wait set sees through the logging wrapper
  CanTransport* const buses[] = {&rx0, &logged1};
  CanWaitSet ws(buses);
  ASSERT_TRUE(ws.usable());
  ASSERT_EQ(ws.size(), 2U);
  CanFrame out;
  while (rx0.receive(out, nanoseconds(0)) == CanStatus::kOk) {
  }
  while (rx1.receive(out, nanoseconds(0)) == CanStatus::kOk) {
  }
  // Nothing queued: the wait elapses and reports no bus.
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(ws.wait(milliseconds(20)), 0U);
  EXPECT_GE(std::chrono::steady_clock::now() - t0, milliseconds(20));
  // 40 frames on the first bus only: bit 0, then more than one batch of 32, in order.
  CanFrame f;
  f.len = 2;
  for (int i = 0; i < 40; ++i) {
    f.id = 0x100U + static_cast<std::uint32_t>(i);
    f.data[0] = static_cast<std::uint8_t>(i);
    ASSERT_EQ(tx0.send(f), CanStatus::kOk) << i;
  }
  EXPECT_EQ(ws.wait(milliseconds(1000)), 1U);
  ASSERT_EQ(rx0.receive(out, nanoseconds(0)), CanStatus::kOk);
  EXPECT_EQ(out.id, 0x100U);
  // The rest of the batch waits in the transport: reported at once, even with nothing in the kernel.
  EXPECT_TRUE(rx0.has_buffered());
  EXPECT_EQ(ws.wait(nanoseconds(0)) & 1U, 1U);
  comand::test::AllocationCounter alloc;
  int got = 1;
  std::uint64_t bad_order = 0;
  while (rx0.receive(out, milliseconds(100)) == CanStatus::kOk) {
    if (out.id != 0x100U + static_cast<std::uint32_t>(got) || out.data[0] != got) ++bad_order;
    ++got;
    if (got == 40) break;
  }
  EXPECT_EQ(alloc.count(), 0U);
  EXPECT_EQ(got, 40);
  EXPECT_EQ(bad_order, 0U);
  EXPECT_FALSE(rx0.has_buffered());
  EXPECT_EQ(rx0.counters().rx_frames, 40U);
  // A frame on the second bus: bit 1 only, read through the logging wrapper.
  f.id = 0x181;
  ASSERT_EQ(tx1.send(f), CanStatus::kOk);
  EXPECT_EQ(ws.wait(milliseconds(1000)), 2U);
  ASSERT_EQ(logged1.receive(out, nanoseconds(0)), CanStatus::kOk);
  EXPECT_EQ(out.id, 0x181U);
  EXPECT_EQ(logged1.receive(out, nanoseconds(0)), CanStatus::kWouldBlock);
  std::error_code ec;
  std::filesystem::remove("/tmp/comand_waitset_test.log", ec);
}

TEST(CanWaitSet, NotUsableWithoutADescriptorForEveryBus) {
  InprocBus bus("b");
  auto a = bus.open({});
  CanTransport* const one[] = {a.get()};
  EXPECT_FALSE(CanWaitSet(one).usable());  // the in-process bus has no descriptor
  EXPECT_EQ(CanWaitSet(one).wait(milliseconds(1)), 0U);
  EXPECT_FALSE(CanWaitSet(std::span<CanTransport* const>{}).usable());
}

}  // namespace
}  // namespace comand::hal
