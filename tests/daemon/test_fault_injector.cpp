// daemon/fault_injector.* frame by frame, between a master and a raw "wire" endpoint of an
// in-process bus: what each injected fault does to the frames and bus events the master sees,
// and what ends it. (End to end through the runtime: test_runtime_faults.cpp.)
#include <gtest/gtest.h>

#include <chrono>

#include "daemon/fault_injector.hpp"
#include "hal/canopen.hpp"
#include "hal/cia402.hpp"
#include "hal/inproc_bus.hpp"

namespace comand::daemon {
namespace {

namespace co = hal::canopen;
namespace cia = hal::cia402;
using std::chrono::nanoseconds;

class Injector : public ::testing::Test {
 protected:
  hal::InprocBus bus;
  std::unique_ptr<hal::InprocEndpoint> master_end = bus.open({.fd = false});
  std::unique_ptr<hal::InprocEndpoint> wire = bus.open({.fd = false});
  FaultInjectingTransport master{*master_end};

  // A TPDO1 of `node` (statusword, position) as a drive sends it.
  void send_tpdo1(std::uint8_t node, std::uint16_t statusword) {
    hal::CanFrame f;
    f.id = co::tpdo_cob_id(1, node);
    f.len = 6;
    co::write_le(f.data, 0, 2, statusword);
    co::write_le(f.data, 2, 4, 0x12345678U);
    ASSERT_EQ(wire->send(f), hal::CanStatus::kOk);
  }
  bool next(hal::CanFrame& f) { return master.receive(f, nanoseconds(0)) == hal::CanStatus::kOk; }
};

TEST_F(Injector, DriveFaultRewritesOnlyThatStatuswordUntilTheFaultResetEdge) {
  const std::uint16_t enabled = cia::encode_statusword(cia::State::kOperationEnabled);
  master.set(InjectedFault::kDriveFault, 7, true);
  EXPECT_EQ(master.active(), 1);
  send_tpdo1(7, enabled);
  send_tpdo1(8, enabled);
  hal::CanFrame f;
  // First the drive's "EMCY" (generic error), then its TPDO1 reading Fault, the other untouched.
  ASSERT_TRUE(next(f));
  std::uint8_t node = 0;
  co::Emcy e;
  ASSERT_EQ(co::parse_emcy(f, node, e), co::Parse::kOk);
  EXPECT_EQ(node, 7);
  EXPECT_EQ(e.error_code, 0x1000);
  ASSERT_TRUE(next(f));
  EXPECT_EQ(cia::decode_statusword(static_cast<std::uint16_t>(f.data[0] | (f.data[1] << 8U))), cia::State::kFault);
  EXPECT_EQ(f.data[2], 0x78);  // the rest of the PDO is left alone
  ASSERT_TRUE(next(f));
  EXPECT_EQ(cia::decode_statusword(static_cast<std::uint16_t>(f.data[0] | (f.data[1] << 8U))),
            cia::State::kOperationEnabled);
  // A controlword without bit 7 does not end it; the fault-reset edge does (and reaches the drive).
  hal::CanFrame rpdo;
  rpdo.id = co::rpdo_cob_id(1, 7);
  rpdo.len = 4;
  co::write_le(rpdo.data, 0, 2, cia::kCwEnableOperation);
  ASSERT_EQ(master.send(rpdo), hal::CanStatus::kOk);
  EXPECT_TRUE(master.drive_fault(7));
  co::write_le(rpdo.data, 0, 2, cia::kCwFaultReset);
  ASSERT_EQ(master.send(rpdo), hal::CanStatus::kOk);
  EXPECT_FALSE(master.drive_fault(7));
  EXPECT_EQ(master.active(), 0);
  hal::CanFrame got;
  int at_drive = 0;
  while (wire->receive(got, nanoseconds(0)) == hal::CanStatus::kOk) ++at_drive;
  EXPECT_EQ(at_drive, 2);
  ASSERT_TRUE(next(f));  // EMCY 0x0000: error reset
  ASSERT_EQ(co::parse_emcy(f, node, e), co::Parse::kOk);
  EXPECT_EQ(e.error_code, 0x0000);
  send_tpdo1(7, enabled);
  ASSERT_TRUE(next(f));
  EXPECT_EQ(cia::decode_statusword(static_cast<std::uint16_t>(f.data[0] | (f.data[1] << 8U))),
            cia::State::kOperationEnabled);
}

TEST_F(Injector, SilencedNodeSendsNothingTheOthersStillDo) {
  master.set(InjectedFault::kSilentNode, 7, true);
  send_tpdo1(7, 0);
  ASSERT_EQ(wire->send(co::make_heartbeat(7, co::NmtState::kOperational)), hal::CanStatus::kOk);
  ASSERT_EQ(wire->send(co::make_emcy(7, {})), hal::CanStatus::kOk);
  send_tpdo1(9, 0);
  hal::CanFrame f;
  ASSERT_TRUE(next(f));  // the three frames of node 7 are dropped in one receive()
  EXPECT_EQ(f.id, co::tpdo_cob_id(1, 9));
  EXPECT_FALSE(next(f));
  master.clear_all();
  send_tpdo1(7, 0);
  ASSERT_TRUE(next(f));
  EXPECT_EQ(f.id, co::tpdo_cob_id(1, 7));
}

TEST_F(Injector, BusOffStopsBothDirectionsAndRestartsWhenCleared) {
  master.set(InjectedFault::kBusOff, 0, true);
  hal::CanBusEvent ev;
  ASSERT_TRUE(master.poll_event(ev));
  EXPECT_EQ(ev.kind, hal::CanBusEvent::Kind::kBusOff);
  EXPECT_EQ(master.bus_state(), hal::BusState::kBusOff);
  EXPECT_EQ(master.send(co::make_sync(1)), hal::CanStatus::kBusOff);
  send_tpdo1(7, 0);
  hal::CanFrame f;
  EXPECT_FALSE(next(f));
  master.set(InjectedFault::kBusOff, 0, false);
  ASSERT_TRUE(master.poll_event(ev));
  EXPECT_EQ(ev.kind, hal::CanBusEvent::Kind::kRestarted);
  EXPECT_EQ(master.bus_state(), hal::BusState::kErrorActive);
  EXPECT_EQ(master.send(co::make_sync(1)), hal::CanStatus::kOk);
  send_tpdo1(7, 0);
  EXPECT_TRUE(next(f));
}

TEST_F(Injector, ImuFaultAndGarbageData) {
  master.set(InjectedFault::kImuFault, 40, true, 0x5010);
  hal::CanFrame f;
  std::uint8_t node = 0;
  co::Emcy e;
  ASSERT_TRUE(next(f));
  ASSERT_EQ(co::parse_emcy(f, node, e), co::Parse::kOk);
  EXPECT_EQ(node, 40);
  EXPECT_EQ(e.error_code, 0x5010);
  master.set(InjectedFault::kImuFault, 40, false);
  ASSERT_TRUE(next(f));
  ASSERT_EQ(co::parse_emcy(f, node, e), co::Parse::kOk);
  EXPECT_EQ(e.error_code, 0x0000);
  // Garbage: the orientation (first 8 bytes of TPDO1) reads zero, no EMCY.
  master.set(InjectedFault::kImuBadData, 40, true);
  hal::CanFrame q;
  q.id = co::tpdo_cob_id(1, 40);
  q.len = 8;
  co::write_le(q.data, 0, 2, 16384U);
  ASSERT_EQ(wire->send(q), hal::CanStatus::kOk);
  ASSERT_TRUE(next(f));
  EXPECT_EQ(f.id, q.id);
  for (int k = 0; k < 8; ++k) EXPECT_EQ(f.data[static_cast<std::size_t>(k)], 0) << k;
  EXPECT_FALSE(next(f));
}

}  // namespace
}  // namespace comand::daemon
