// Tests sim/drives/emulated_node.* and drive_network.*: the emulated drive's CANopen behaviour seen
// from a raw master endpoint (boot-up, NMT, SDO server and its aborts, PDO configuration rules,
// SYNC-driven TPDOs with transmission type and start value, RPDO applied at the next SYNC, RPDO
// deadline, length errors, injected faults).
#include <gtest/gtest.h>

#include "hal/canopen.hpp"
#include "hal/cia402.hpp"
#include "hal/inproc_bus.hpp"
#include "hal/protocol.hpp"
#include "hal/bus_plan.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/emulated_node.hpp"
#include "tests/support/paths.hpp"

namespace comand::sim {
namespace {

namespace co = hal::canopen;
namespace ab = hal::canopen::sdo_abort;
namespace pr = hal::protocol;
namespace cia = hal::cia402;
using std::chrono::nanoseconds;

class Drive : public ::testing::Test {
 protected:
  hal::InprocBus bus;
  std::unique_ptr<hal::InprocEndpoint> master = bus.open({.fd = false});
  std::unique_ptr<hal::InprocEndpoint> wire = bus.open({.fd = false});
  cia::JointScaling scaling{.counts_per_rev = 4096, .gear_ratio = 100, .direction = 1, .offset_rad = 0, .rated_torque_nm = 40};
  EmulatedDrive drive{*wire, 7, scaling};
  std::int64_t t = 0;

  // Deliver everything the master sent to the drive.
  void pump() {
    hal::CanFrame f;
    while (wire->receive(f, nanoseconds(0)) == hal::CanStatus::kOk) {
      if (f.id == co::kSyncCobId) {
        std::uint8_t c = 0;
        ASSERT_EQ(co::parse_sync(f, c), co::Parse::kOk);
        drive.on_sync(c, t);
      } else {
        drive.on_frame(f, t);
      }
    }
    drive.poll(t);
  }
  bool next(hal::CanFrame& f) { return master->receive(f, nanoseconds(0)) == hal::CanStatus::kOk; }
  void drain() {
    hal::CanFrame f;
    while (next(f)) {
    }
  }
  // One SDO transfer; returns the reply.
  co::SdoMessage sdo(co::SdoMessage::Kind kind, std::uint16_t index, std::uint8_t sub, std::uint32_t value = 0,
                     std::uint8_t size = 0) {
    drain();
    EXPECT_EQ(master->send(co::make_sdo(7, {kind, index, sub, size, value})), hal::CanStatus::kOk);
    pump();
    hal::CanFrame f;
    co::SdoMessage m;
    EXPECT_TRUE(next(f));
    EXPECT_EQ(co::parse_sdo(f, 7, false, m), co::Parse::kOk);
    return m;
  }
  std::uint32_t write(std::uint16_t index, std::uint8_t sub, std::uint32_t value, std::uint8_t size) {
    const co::SdoMessage m = sdo(co::SdoMessage::Kind::kDownloadRequest, index, sub, value, size);
    return m.kind == co::SdoMessage::Kind::kAbort ? m.value : 0;
  }
  void configure_pdos(std::uint8_t divider = 1, std::uint8_t start = 1) {
    const pr::PdoSet s = pr::drive_pdos(false);
    for (int i = 0; i < 2; ++i) {
      const auto comm = static_cast<std::uint16_t>(pr::kTpdoComm + i);
      const auto map = static_cast<std::uint16_t>(pr::kTpdoMap + i);
      ASSERT_EQ(write(map, 0, 0, 1), 0U);
      for (std::uint8_t e = 0; e < s.tpdo[static_cast<std::size_t>(i)].count; ++e) {
        ASSERT_EQ(write(map, static_cast<std::uint8_t>(e + 1), s.tpdo[static_cast<std::size_t>(i)].entries[e].encode(), 4), 0U);
      }
      ASSERT_EQ(write(map, 0, s.tpdo[static_cast<std::size_t>(i)].count, 1), 0U);
      ASSERT_EQ(write(comm, 2, divider, 1), 0U);
      ASSERT_EQ(write(comm, 6, start, 1), 0U);
      ASSERT_EQ(write(comm, 1, co::tpdo_cob_id(i + 1, 7), 4), 0U);
    }
    ASSERT_EQ(write(pr::kRpdoMap, 0, 0, 1), 0U);
    ASSERT_EQ(write(pr::kRpdoMap, 1, 0x60400010, 4), 0U);
    ASSERT_EQ(write(pr::kRpdoMap, 2, 0x60710010, 4), 0U);
    ASSERT_EQ(write(pr::kRpdoMap, 0, 2, 1), 0U);
    ASSERT_EQ(write(pr::kRpdoComm, 5, 20, 2), 0U);
    ASSERT_EQ(write(pr::kRpdoComm, 1, co::rpdo_cob_id(1, 7), 4), 0U);
    ASSERT_EQ(write(pr::kSyncOverflow, 0, 240, 1), 0U);
    ASSERT_EQ(write(cia::kModesOfOperation, 0, 10, 1), 0U);
  }
  void send_rpdo(std::uint16_t cw, std::int16_t torque_permille, std::uint8_t len = 4) {
    hal::CanFrame f;
    f.id = co::rpdo_cob_id(1, 7);
    f.len = len;
    co::write_le(f.data, 0, 2, cw);
    co::write_le(f.data, 2, 2, static_cast<std::uint16_t>(torque_permille));
    ASSERT_EQ(master->send(f), hal::CanStatus::kOk);
  }
  void sync(std::uint8_t counter) {
    t += 1'000'000;
    ASSERT_EQ(master->send(co::make_sync(counter)), hal::CanStatus::kOk);
    pump();
  }
  void start() {
    ASSERT_EQ(master->send(co::make_nmt(co::NmtCommand::kStart, 0)), hal::CanStatus::kOk);
    pump();
  }
};

TEST_F(Drive, BootsWithBootUpMessageAndObeysNmt) {
  drive.power_on(t);
  hal::CanFrame f;
  ASSERT_TRUE(next(f));
  std::uint8_t node = 0;
  co::NmtState s{};
  ASSERT_EQ(co::parse_heartbeat(f, node, s), co::Parse::kOk);
  EXPECT_EQ(node, 7);
  EXPECT_EQ(s, co::NmtState::kBootUp);
  EXPECT_EQ(drive.nmt_state(), co::NmtState::kPreOperational);
  ASSERT_EQ(master->send(co::make_nmt(co::NmtCommand::kStart, 8)), hal::CanStatus::kOk);  // other node
  pump();
  EXPECT_EQ(drive.nmt_state(), co::NmtState::kPreOperational);
  start();
  EXPECT_EQ(drive.nmt_state(), co::NmtState::kOperational);
  ASSERT_EQ(master->send(co::make_nmt(co::NmtCommand::kStop, 7)), hal::CanStatus::kOk);
  pump();
  EXPECT_EQ(drive.nmt_state(), co::NmtState::kStopped);
  drain();
  // Stopped: no SDO service.
  ASSERT_EQ(master->send(co::make_sdo(7, {co::SdoMessage::Kind::kUploadRequest, 0x1000, 0, 0, 0})), hal::CanStatus::kOk);
  pump();
  EXPECT_FALSE(next(f));
  ASSERT_EQ(master->send(co::make_nmt(co::NmtCommand::kResetCommunication, 0)), hal::CanStatus::kOk);
  pump();
  ASSERT_TRUE(next(f));
  ASSERT_EQ(co::parse_heartbeat(f, node, s), co::Parse::kOk);
  EXPECT_EQ(s, co::NmtState::kBootUp);
  EXPECT_EQ(drive.counters().boots, 2U);
}

TEST_F(Drive, SdoServerAnswersAndAbortsPerCiA301) {
  drive.power_on(t);
  co::SdoMessage m = sdo(co::SdoMessage::Kind::kUploadRequest, 0x1000, 0);
  EXPECT_EQ(m.kind, co::SdoMessage::Kind::kUploadResponse);
  EXPECT_EQ(m.value, cia::kDeviceTypeServo);
  EXPECT_EQ(m.size, 4);
  EXPECT_EQ(write(0x1000, 0, 1, 4), ab::kReadOnly);
  EXPECT_EQ(write(0x6041, 0, 1, 2), ab::kReadOnly);
  EXPECT_EQ(write(0x2345, 0, 1, 4), ab::kNoObject);
  EXPECT_EQ(write(0x6040, 3, 1, 2), ab::kNoSubindex);
  EXPECT_EQ(write(0x1017, 0, 100, 4), ab::kLengthMismatch);  // u16 written with 4 bytes
  EXPECT_EQ(write(cia::kModesOfOperation, 0, 7, 1), ab::kValueRange);  // interpolated position: not offered
  EXPECT_EQ(write(cia::kModesOfOperation, 0, 3, 1), ab::kValueRange);  // profile velocity: not offered
  EXPECT_EQ(write(cia::kModesOfOperation, 0, 8, 1), 0U);               // CSP (0x6502 bit 7)
  EXPECT_EQ(write(cia::kModesOfOperation, 0, 9, 1), 0U);               // CSV (bit 8)
  EXPECT_EQ(write(cia::kModesOfOperation, 0, 10, 1), 0U);              // CST (bit 9)
  EXPECT_EQ(write(pr::kSyncOverflow, 0, 1, 1), ab::kValueRange);
  EXPECT_EQ(write(pr::kTpdoComm, 2, 0, 1), ab::kValueRange);  // acyclic types unsupported
  // Mapping rules: PDO must be invalid, count 0 while editing, objects mappable, length fits.
  EXPECT_EQ(write(pr::kTpdoMap, 1, 0x60710010, 4), ab::kCannotMap);  // target torque in a TPDO
  EXPECT_EQ(write(pr::kTpdoMap, 1, 0x60640020, 4), 0U);
  EXPECT_EQ(write(pr::kTpdoMap, 2, 0x606C0020, 4), 0U);
  EXPECT_EQ(write(pr::kTpdoMap, 3, 0x60410010, 4), 0U);
  EXPECT_EQ(write(pr::kTpdoMap, 0, 3, 1), ab::kPdoTooLong);  // 10 bytes on a classic bus
  EXPECT_EQ(write(pr::kTpdoMap, 0, 2, 1), 0U);
  EXPECT_EQ(write(pr::kTpdoMap, 1, 0x60410010, 4), ab::kUnsupportedAccess);  // count != 0
  EXPECT_EQ(write(pr::kTpdoComm, 1, co::tpdo_cob_id(1, 7), 4), 0U);
  EXPECT_EQ(write(pr::kTpdoMap, 0, 0, 1), ab::kDeviceState);  // PDO valid
  EXPECT_EQ(write(pr::kTpdoComm, 1, 0x199, 4), ab::kValueRange);  // change COB-ID while valid
  m = sdo(co::SdoMessage::Kind::kUploadRequest, pr::kTpdoMap, 2);
  EXPECT_EQ(m.value, 0x606C0020U);
  // A malformed request gets an abort, not silence.
  drain();
  hal::CanFrame bad = co::make_sdo(7, {co::SdoMessage::Kind::kUploadRequest, 0x1000, 0, 0, 0});
  bad.data[0] = 0xE0;
  ASSERT_EQ(master->send(bad), hal::CanStatus::kOk);
  pump();
  hal::CanFrame f;
  ASSERT_TRUE(next(f));
  ASSERT_EQ(co::parse_sdo(f, 7, false, m), co::Parse::kOk);
  EXPECT_EQ(m.kind, co::SdoMessage::Kind::kAbort);
  EXPECT_EQ(m.value, ab::kBadCommand);
}

// 0x6098 (homing method, INTEGER8): the methods CiA 402-2 reserves and vendor methods, which this
// drive does not have, are refused with the abort a real drive gives for an unsupported value
// (0x06090030, value range exceeded), and the method stored before stays; the ones it has are
// stored and read back.
TEST_F(Drive, HomingMethodsItDoesNotHaveAreRefusedWithValueRangeExceeded) {
  drive.power_on(t);
  auto method = [&] {
    const co::SdoMessage m = sdo(co::SdoMessage::Kind::kUploadRequest, cia::kHomingMethod, 0);
    EXPECT_EQ(m.kind, co::SdoMessage::Kind::kUploadResponse);
    return static_cast<std::int8_t>(static_cast<std::uint8_t>(m.value));
  };
  EXPECT_EQ(method(), 37);  // the EDS default
  ASSERT_EQ(write(cia::kHomingMethod, 0, 1, 1), 0U);
  for (const int bad : {15, 16, 31, 32, 36, 38, 127, -1, -128}) {
    EXPECT_EQ(write(cia::kHomingMethod, 0, static_cast<std::uint8_t>(static_cast<std::int8_t>(bad)), 1), ab::kValueRange) << bad;
    EXPECT_EQ(method(), 1) << "after refusing " << bad;
  }
  EXPECT_EQ(ab::kValueRange, 0x06090030U);
  for (const int good : {0, 1, 14, 17, 30, 33, 34, 35, 37}) {
    EXPECT_EQ(write(cia::kHomingMethod, 0, static_cast<std::uint8_t>(good), 1), 0U) << good;
    EXPECT_EQ(method(), good);
  }
  EXPECT_EQ(write(cia::kHomingMethod, 0, 1, 4), ab::kLengthMismatch);  // INTEGER8 written with 4 bytes
  EXPECT_EQ(write(cia::kHomingMethod, 1, 1, 1), ab::kNoSubindex);
}

TEST_F(Drive, NoPdoBeforeConfigurationAndStart) {
  drive.power_on(t);
  drain();
  sync(1);
  hal::CanFrame f;
  EXPECT_FALSE(next(f));  // PDOs invalid after boot, pre-operational
  configure_pdos();
  drain();
  sync(2);
  EXPECT_FALSE(next(f));  // configured but pre-operational
  start();
  sync(3);
  ASSERT_TRUE(next(f));
  EXPECT_EQ(f.id, co::tpdo_cob_id(1, 7));
  EXPECT_EQ(f.len, 6);
  ASSERT_TRUE(next(f));
  EXPECT_EQ(f.id, co::tpdo_cob_id(2, 7));
}

TEST_F(Drive, TransmissionTypeAndStartValueSelectTheSyncSlot) {
  drive.power_on(t);
  configure_pdos(4, 3);
  start();
  drain();
  std::vector<int> slots;
  for (std::uint8_t c = 1; c <= 12; ++c) {
    sync(c);
    hal::CanFrame f;
    int n = 0;
    while (next(f)) n += f.id == co::tpdo_cob_id(1, 7) ? 1 : 0;
    if (n > 0) slots.push_back(c);
  }
  EXPECT_EQ(slots, (std::vector<int>{3, 7, 11}));
}

TEST_F(Drive, RpdoTorqueIsAppliedAtTheNextSyncAndOnlyWhenEnabled) {
  drive.power_on(t);
  configure_pdos();
  start();
  sync(1);
  for (std::uint16_t cw : {cia::kCwShutdown, cia::kCwSwitchOn}) {
    send_rpdo(cw, 500);
    pump();
    EXPECT_EQ(drive.applied_torque_nm(), 0.0);
    sync(2);
    EXPECT_EQ(drive.applied_torque_nm(), 0.0);  // not enabled yet
  }
  send_rpdo(cia::kCwEnableOperation, 500);
  pump();
  EXPECT_EQ(drive.state(), cia::State::kSwitchedOn);  // latched, not yet applied
  sync(3);
  EXPECT_EQ(drive.state(), cia::State::kOperationEnabled);
  EXPECT_DOUBLE_EQ(drive.applied_torque_nm(), 20.0);
  send_rpdo(cia::kCwEnableOperation, -250);
  pump();
  EXPECT_DOUBLE_EQ(drive.applied_torque_nm(), 20.0);  // until the next SYNC
  sync(4);
  EXPECT_DOUBLE_EQ(drive.applied_torque_nm(), -10.0);
  // Max torque 0x6072 clamps.
  ASSERT_EQ(write(cia::kMaxTorque, 0, 100, 2), 0U);
  send_rpdo(cia::kCwEnableOperation, 900);
  sync(5);
  EXPECT_DOUBLE_EQ(drive.applied_torque_nm(), 4.0);
}

TEST_F(Drive, RpdoDeadlineFaultsWithEmcy8250AndLengthErrorsRaiseEmcy) {
  drive.power_on(t);
  configure_pdos();
  start();
  for (std::uint16_t cw : {cia::kCwShutdown, cia::kCwSwitchOn, cia::kCwEnableOperation}) {
    send_rpdo(cw, 0);
    sync(1);
  }
  ASSERT_EQ(drive.state(), cia::State::kOperationEnabled);
  drain();
  send_rpdo(cia::kCwEnableOperation, 0, 3);  // too short
  sync(2);
  hal::CanFrame f;
  bool saw8210 = false;
  while (next(f)) {
    std::uint8_t node = 0;
    co::Emcy e;
    if (co::parse_emcy(f, node, e) == co::Parse::kOk && e.error_code == 0x8210) saw8210 = true;
  }
  EXPECT_TRUE(saw8210);
  EXPECT_EQ(drive.counters().rpdo_length_errors, 1U);
  // Silence for more than 20 ms.
  for (int i = 0; i < 25; ++i) sync(3);
  EXPECT_EQ(drive.state(), cia::State::kFault);
  EXPECT_EQ(drive.applied_torque_nm(), 0.0);
  bool saw8250 = false;
  while (next(f)) {
    std::uint8_t node = 0;
    co::Emcy e;
    if (co::parse_emcy(f, node, e) == co::Parse::kOk && e.error_code == 0x8250) {
      saw8250 = true;
      EXPECT_EQ(e.error_register & 0x11, 0x11);
    }
  }
  EXPECT_TRUE(saw8250);
}

TEST_F(Drive, InjectedFaultsDropAndCorruptTpdos) {
  drive.power_on(t);
  configure_pdos();
  start();
  drain();
  drive.faults.drop_tpdos = 1;
  drive.faults.malformed_tpdos = 1;
  sync(1);
  hal::CanFrame f;
  ASSERT_TRUE(next(f));  // TPDO1 dropped, TPDO2 malformed
  EXPECT_EQ(f.id, co::tpdo_cob_id(2, 7));
  EXPECT_EQ(f.len, 5);
  EXPECT_FALSE(next(f));
  sync(2);
  int n = 0;
  while (next(f)) ++n;
  EXPECT_EQ(n, 2);
  drive.faults.silent = true;
  sync(3);
  EXPECT_FALSE(next(f));
}

TEST_F(Drive, TpdoCarriesScaledState) {
  drive.power_on(t);
  configure_pdos();
  start();
  drain();
  drive.set_sample({0.5, -1.0, 12.0});
  sync(1);
  hal::CanFrame f1, f2;
  ASSERT_TRUE(next(f1));
  ASSERT_TRUE(next(f2));
  EXPECT_EQ(static_cast<std::int32_t>(co::read_le(f1.payload(), 2, 4)), scaling.position_counts(0.5));
  EXPECT_EQ(static_cast<std::int32_t>(co::read_le(f2.payload(), 0, 4)), scaling.velocity_counts_per_s(-1.0));
  EXPECT_EQ(static_cast<std::int16_t>(co::read_le(f2.payload(), 4, 2)), 300);  // 12 N·m of 40
  EXPECT_EQ(cia::decode_statusword(static_cast<std::uint16_t>(co::read_le(f1.payload(), 0, 2))),
            cia::State::kSwitchOnDisabled);
}


// Abort connection option code 0x6007 (CiA 402): what the drive does when the master's heartbeat
// (consumed by 0x1016) stops while RPDOs keep coming (a stuck host). 0 nothing, 1 Fault, 2
// Switch On Disabled (disable voltage), 3 quick stop then Switch On Disabled; torque off in 1-3,
// and "enable operation" RPDOs from the stuck master do not resume it. Other values are refused.
TEST_F(Drive, AbortConnectionOptionSelectsTheReactionToALostMasterHeartbeat) {
  const hal::CanFrame master_hb = co::make_heartbeat(pr::kMasterNodeId, co::NmtState::kOperational);
  for (const std::int16_t option : {0, 1, 2, 3}) {
    SCOPED_TRACE(option);
    drive.power_on(t);  // everything but the counters back to its boot state
    const std::uint64_t lost_before = drive.counters().heartbeats_lost;
    drain();
    configure_pdos();
    ASSERT_EQ(write(pr::kConsumerHeartbeat, 1, (std::uint32_t{pr::kMasterNodeId} << 16U) | 50U, 4), 0U);
    ASSERT_EQ(write(pr::kAbortConnectionOption, 0, static_cast<std::uint16_t>(option), 2), 0U);
    start();
    for (std::uint16_t cw : {cia::kCwShutdown, cia::kCwSwitchOn, cia::kCwEnableOperation}) {
      ASSERT_EQ(master->send(master_hb), hal::CanStatus::kOk);
      send_rpdo(cw, 500);
      sync(1);
    }
    ASSERT_EQ(drive.state(), cia::State::kOperationEnabled);
    send_rpdo(cia::kCwEnableOperation, 500);
    sync(1);
    ASSERT_GT(drive.applied_torque_nm(), 1.0);
    // 60 ms of RPDOs without the master's heartbeat (consumer time 50 ms, RPDO deadline 20 ms
    // never reached).
    for (int i = 0; i < 60; ++i) {
      send_rpdo(cia::kCwEnableOperation, 500);
      sync(1);
    }
    EXPECT_EQ(drive.counters().heartbeats_lost, lost_before + 1U);
    switch (option) {
      case 0:
        EXPECT_EQ(drive.state(), cia::State::kOperationEnabled);
        EXPECT_GT(drive.applied_torque_nm(), 1.0);
        break;
      case 1:
        EXPECT_EQ(drive.state(), cia::State::kFault);
        EXPECT_EQ(drive.applied_torque_nm(), 0.0);
        break;
      default:
        EXPECT_EQ(drive.state(), cia::State::kSwitchOnDisabled);
        EXPECT_EQ(drive.applied_torque_nm(), 0.0);
        break;
    }
    bool saw8130 = false;
    hal::CanFrame f;
    while (next(f)) {
      std::uint8_t node = 0;
      co::Emcy e;
      if (co::parse_emcy(f, node, e) == co::Parse::kOk && e.error_code == pr::kEmcyHeartbeat) saw8130 = true;
    }
    EXPECT_EQ(saw8130, option != 0);
  }
  for (const std::int16_t bad : {4, -1, 0x7FFF}) {
    EXPECT_EQ(write(pr::kAbortConnectionOption, 0, static_cast<std::uint16_t>(bad), 2), ab::kValueRange) << bad;
  }
}

// Option 3 passes through Quick Stop Active: the stuck master's "enable operation" in the same
// SYNC period would resume the drive (T16), so Switch On Disabled (T12) comes first.
TEST_F(Drive, QuickStopAbortCannotBeUndoneByAStuckMaster) {
  drive.power_on(t);
  configure_pdos();
  ASSERT_EQ(write(pr::kConsumerHeartbeat, 1, (std::uint32_t{pr::kMasterNodeId} << 16U) | 5U, 4), 0U);
  ASSERT_EQ(write(pr::kAbortConnectionOption, 0, 3, 2), 0U);
  start();
  for (std::uint16_t cw : {cia::kCwShutdown, cia::kCwSwitchOn, cia::kCwEnableOperation}) {
    ASSERT_EQ(master->send(co::make_heartbeat(pr::kMasterNodeId, co::NmtState::kOperational)), hal::CanStatus::kOk);
    send_rpdo(cw, 0);
    sync(1);
  }
  ASSERT_EQ(drive.state(), cia::State::kOperationEnabled);
  cia::State seen = cia::State::kOperationEnabled;
  for (int i = 0; i < 10; ++i) {
    send_rpdo(cia::kCwEnableOperation, 300);
    sync(1);
    if (drive.state() == cia::State::kOperationEnabled && seen != cia::State::kOperationEnabled) {
      ADD_FAILURE() << "re-enabled after the abort at step " << i;
    }
    seen = drive.state();
  }
  EXPECT_EQ(drive.state(), cia::State::kSwitchOnDisabled);
  EXPECT_EQ(drive.applied_torque_nm(), 0.0);
}

// The network of the classic plan (16 buses) fed by a master that ran ahead: each bus holds the
// SYNCs of three cycles (counters 101, 102, 103) when the network polls. The physics advances once per
// cycle, three times, not once per queued SYNC per bus (the bug seen in the VM: a lagging coman-sim
// stepped its world 15 times per master cycle and the robot fell); every node still answers every
// SYNC. Then a new master counting from 1 again starts a new cycle at once.
TEST(DriveNetworkSync, QueuedSyncsOfALaggingBusAdvanceThePhysicsOncePerCycle) {
  const hal::BusPlan plan = hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_classic.yaml");
  ASSERT_EQ(plan.buses.size(), 16U);
  hal::InprocBus wire_of[16];
  std::vector<std::unique_ptr<hal::InprocEndpoint>> masters, nodes;
  std::vector<hal::CanTransport*> raw;
  for (auto& w : wire_of) {
    masters.push_back(w.open({.fd = false}));
    nodes.push_back(w.open({.fd = false}));
    raw.push_back(nodes.back().get());
  }
  IntegratorPhysics physics(plan.joints.size());
  DriveNetwork net(plan, raw, physics);
  net.power_on(0);
  (void)net.poll(0);
  for (std::uint8_t c : {101, 102, 103}) {
    for (auto& m : masters) ASSERT_EQ(m->send(co::make_sync(c)), hal::CanStatus::kOk);
  }
  (void)net.poll(1'000'000);
  // Two cycles ended by the next one's SYNC, the third by its SYNC on every bus.
  EXPECT_EQ(net.steps(), 3U);
  // A new master: counter 1 again, far behind 103 → a new cycle, not a backlog.
  for (auto& m : masters) ASSERT_EQ(m->send(co::make_sync(1)), hal::CanStatus::kOk);
  (void)net.poll(2'000'000);
  EXPECT_EQ(net.steps(), 4U);
  // A bus that misses a SYNC (leg_05 silent in cycle 2): the cycle ends when cycle 3 begins.
  for (std::size_t b = 0; b < masters.size(); ++b) {
    if (b != 4) {
      ASSERT_EQ(masters[b]->send(co::make_sync(2)), hal::CanStatus::kOk);
    }
  }
  (void)net.poll(3'000'000);
  EXPECT_EQ(net.steps(), 4U);
  for (auto& m : masters) ASSERT_EQ(m->send(co::make_sync(3)), hal::CanStatus::kOk);
  (void)net.poll(4'000'000);
  EXPECT_EQ(net.steps(), 6U);
}

}  // namespace
}  // namespace comand::sim
