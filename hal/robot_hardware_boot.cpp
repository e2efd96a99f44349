// RobotHardware boot scripting: configure() (NMT reset, boot-up, SDO configuration and read-back),
// activate() and deactivate(). Not real-time: these allocate, log and throw. The cyclic PDO path
// (sync/read/write) is in robot_hardware.cpp.
#include "hal/robot_hardware.hpp"
#include "hal/eds_check.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace comand::hal {

namespace co = canopen;
namespace pr = protocol;
// ---------------------------------------------------------------- configuration

void RobotHardware::run_sdo_script(const std::vector<std::vector<SdoStep>>& scripts, bool send_sync) {
  // All nodes in parallel, one transfer per node at a time; a timed-out transfer is repeated up
  // to the node's sdo_retries times.
  std::vector<std::size_t> pos(nodes_.size(), 0);
  std::vector<bool> started(nodes_.size(), false);
  std::vector<int> retries(nodes_.size(), 0);
  std::vector<std::int64_t> wait_start(nodes_.size(), -1);
  std::int64_t next_sync = 0;
  for (;;) {
    bool all_done = true;
    const std::int64_t t = now();
    for (std::size_t i = 0; i < nodes_.size(); ++i) {
      Node& n = nodes_[i];
      const auto& script = scripts[i];
      if (pos[i] >= script.size()) continue;
      all_done = false;
      const SdoStep& step = script[pos[i]];
      char obj[32];
      std::snprintf(obj, sizeof(obj), "0x%04X:%02X", step.index, step.sub);
      if (!started[i]) {
        const auto st = step.op == SdoStep::Op::kWrite ? n.sdo.start_download(step.index, step.sub, step.value, step.size, t)
                                                       : n.sdo.start_upload(step.index, step.sub, t);
        if (st == co::SdoClient::Status::kSendFailed) {
          throw std::runtime_error(describe(n) + ": SDO request for " + obj + " could not be sent");
        }
        started[i] = true;
        continue;
      }
      const co::SdoClient::Status st = n.sdo.poll(t);
      if (st == co::SdoClient::Status::kBusy) continue;
      if (st == co::SdoClient::Status::kTimeout && retries[i] < n.sdo_retries) {
        ++retries[i];
        spdlog::warn("{}: SDO {} timed out, retry {} of {}", describe(n), obj, retries[i], n.sdo_retries);
        started[i] = false;
        continue;
      }
      char val[32];
      std::snprintf(val, sizeof(val), "0x%X", step.value);
      const std::string what = step.op == SdoStep::Op::kWrite ? std::string("SDO write ") + obj + " = " + val
                                                              : std::string("SDO read ") + obj;
      if (st == co::SdoClient::Status::kAborted || st == co::SdoClient::Status::kTimeout) {
        char code[16];
        std::snprintf(code, sizeof(code), "0x%08X", n.sdo.abort_code());
        const std::string tries = retries[i] > 0 ? " (after " + std::to_string(retries[i] + 1) + " attempts)" : "";
        throw std::runtime_error(describe(n) + ": " + (step.what.empty() ? what : step.what + ": " + what) +
                                 (st == co::SdoClient::Status::kTimeout ? " timed out" + tries : " aborted") + ": " + code +
                                 " " + co::sdo_abort_text(n.sdo.abort_code()) + (step.hint.empty() ? "" : "; " + step.hint));
      }
      if (st != co::SdoClient::Status::kDone) {
        throw std::runtime_error(describe(n) + ": " + what + " failed: " + co::to_string(st));
      }
      if (step.op == SdoStep::Op::kVerify || step.op == SdoStep::Op::kCheck) {
        const std::uint32_t size_mask = step.size >= 4 ? 0xFFFFFFFFU : (1U << (8 * step.size)) - 1U;
        const std::uint32_t mask = size_mask & step.mask;
        if ((n.sdo.value() & mask) != (step.value & mask)) {
          char got[64], want[64];
          std::snprintf(got, sizeof(got), step.size >= 4 ? "0x%08X" : "0x%X", n.sdo.value());
          std::snprintf(want, sizeof(want), step.size >= 4 ? "0x%08X" : "0x%X", step.value);
          std::string masked;
          if (mask != size_mask) {
            char m[32];
            std::snprintf(m, sizeof(m), " (bits 0x%08X compared)", mask);
            masked = m;
          }
          if (step.op == SdoStep::Op::kCheck) {
            throw std::runtime_error(describe(n) + ": " + step.what + ": expected " + want + ", seen " + got + masked);
          }
          throw std::runtime_error(describe(n) + ": verification of " + obj + " read " + got + ", expected " + want);
        }
      }
      if (step.op == SdoStep::Op::kWaitHoming) {
        const std::uint32_t sw = n.sdo.value();
        char b[64];
        std::snprintf(b, sizeof(b), "statusword 0x%04X", sw & 0xFFFFU);
        if ((sw & cia402::kSwHomingError) != 0) {
          throw std::runtime_error(describe(n) + ": " + step.what + " failed: " + b + " (bit 13 homing error)");
        }
        // Done: homing attained (bit 12) and the drive stopped (bit 10, target reached).
        if ((sw & cia402::kSwHomingAttained) == 0 || (sw & cia402::kSwTargetReached) == 0) {
          if (wait_start[i] < 0) wait_start[i] = t;
          if (t - wait_start[i] > static_cast<std::int64_t>(step.value) * 1'000'000) {
            const char* state = (sw & cia402::kSwHomingAttained) != 0 ? "home found, the drive has not stopped"
                                                                       : "the drive is still searching";
            throw std::runtime_error(describe(n) + ": " + step.what + " not attained within " + std::to_string(step.value) +
                                     " ms (homing.timeout_ms): " + b + " (" + state + ")");
          }
          started[i] = false;  // read again
          continue;
        }
        wait_start[i] = -1;
      }
      if (step.op == SdoStep::Op::kRead) n.read_value = n.sdo.value();
      if (step.op == SdoStep::Op::kReadString) {
        const auto d = n.sdo.data();
        n.device_name.assign(reinterpret_cast<const char*>(d.data()), d.size());
        while (!n.device_name.empty() && n.device_name.back() == '\0') n.device_name.pop_back();
      }
      ++pos[i];
      started[i] = false;
      retries[i] = 0;
    }
    if (all_done) return;
    if (send_sync && t >= next_sync) {
      sync_counter_ = static_cast<std::uint8_t>(sync_counter_ % pr::kSyncCounterOverflow + 1);
      const CanFrame f = co::make_sync(sync_counter_);
      for (CanTransport* b : buses_) (void)b->send(f);
      const auto period = static_cast<std::int64_t>(1e9 / plan_.cycle_rate_hz);
      next_sync = next_sync + period > t ? next_sync + period : t + period;
    }
    wait_step();
    receive_all(0);
  }
}

void RobotHardware::add_identity_checks(const Node& n, std::vector<SdoStep>& s) const {
  const eds::DeviceDescription& d = *n.eds;
  const std::string from = " from " + d.source;
  if (n.joint >= 0) {
    // A drive: any CiA 402 device (low word = profile 402); the high word (servo, stepper, ...) is
    // the vendor's business.
    s.push_back({SdoStep::Op::kCheck, pr::kDeviceType, 0, cia402::kDeviceTypeServo, 4, 0x0000FFFFU,
                 "device type 0x1000:00 (profile 402 in the low word, CiA 402 drive)"});
  } else if (n.other >= 0) {
    // Any other node: the profile (low word) its EDS/DCF gives, e.g. 401 for an I/O module; the
    // additional information (high word: which I/O functions) may differ between variants.
    const auto type = static_cast<std::uint32_t>(d.value(pr::kDeviceType, 0).value_or(0));
    s.push_back({SdoStep::Op::kCheck, pr::kDeviceType, 0, type, 4, 0x0000FFFFU,
                 "device type 0x1000:00 (profile " + std::to_string(type & 0xFFFFU) + " in the low word" + from + ")"});
  } else {
    s.push_back({SdoStep::Op::kCheck, pr::kDeviceType, 0, static_cast<std::uint32_t>(d.value(pr::kDeviceType, 0).value_or(0)), 4,
                 0xFFFFFFFFU, "device type 0x1000:00" + from});
  }
  if (const auto v = d.vendor_id()) s.push_back({SdoStep::Op::kCheck, 0x1018, 1, *v, 4, 0xFFFFFFFFU, "identity 0x1018:01 (vendor-ID)" + from});
  if (const auto p = d.product_code()) s.push_back({SdoStep::Op::kCheck, 0x1018, 2, *p, 4, 0xFFFFFFFFU, "identity 0x1018:02 (product code)" + from});
  if (const auto r = d.revision()) {
    // EDS: the major revision (high word, CiA 301 §7.5.2.23) must match; a DCF pins the device: all of it.
    s.push_back({SdoStep::Op::kCheck, 0x1018, 3, *r, 4, d.dcf ? 0xFFFFFFFFU : 0xFFFF0000U,
                 std::string("identity 0x1018:03 (revision number") + (d.dcf ? "" : ", major") + ")" + from});
  }
  if (d.dcf) {
    if (const eds::Entry* e = d.find(0x1018, 4); e != nullptr && !e->parameter_value.empty()) {
      if (const auto sn = d.value(0x1018, 4)) {
        s.push_back({SdoStep::Op::kCheck, 0x1018, 4, static_cast<std::uint32_t>(*sn), 4, 0xFFFFFFFFU, "identity 0x1018:04 (serial number)" + from});
      }
    }
  }
  if (const eds::Entry* e = d.find(0x1008, 0); e != nullptr && e->readable()) {
    s.push_back({SdoStep::Op::kReadString, 0x1008, 0, 0, 0, 0, "manufacturer device name 0x1008:00"});
  }
}

void RobotHardware::add_rpdo_and_mode(const Node& n, std::vector<SdoStep>& c, std::vector<SdoStep>& v) const {
  auto w = [&](std::uint16_t idx, std::uint8_t sub, std::uint32_t val, std::uint32_t size) {
    c.push_back({SdoStep::Op::kWrite, idx, sub, val, static_cast<std::uint8_t>(size), 0xFFFFFFFFU, {}});
  };
  auto r = [&](std::uint16_t idx, std::uint8_t sub, std::uint32_t val, std::uint32_t size) {
    v.push_back({SdoStep::Op::kVerify, idx, sub, val, static_cast<std::uint8_t>(size), 0xFFFFFFFFU, {}});
  };
  if (n.pdos.rpdo_count > 0) {
    const std::uint32_t cob = co::rpdo_cob_id(1, n.id);
    const co::PdoMapping& m = n.pdos.rpdo;
    w(pr::kRpdoComm, pr::kCommCobId, co::kPdoInvalid | cob, 4);
    w(pr::kRpdoMap, 0, 0, 1);
    for (std::uint8_t e = 0; e < m.count; ++e) {
      w(pr::kRpdoMap, static_cast<std::uint8_t>(e + 1), m.entries[e].encode(), 4);
      if (n.joint >= 0 && m.entries[e].index == cia402::kTorqueOffset) {
        // The plan's EDS has it, the drive on the bus refuses it: say what to do.
        c.back().what = "torque feed-forward 0x60B2 in RPDO1 (torque_feedforward: true)";
        c.back().hint = "this drive cannot take the torque offset in a PDO although " + n.eds->source +
                        " says it can: set torque_feedforward: false for the joint, or give it the EDS/DCF of the drive "
                        "really fitted";
      }
    }
    w(pr::kRpdoMap, 0, m.count, 1);
    w(pr::kRpdoComm, pr::kCommTransmissionType, 1, 1);
    // RPDO deadline monitoring: every drive has it (eds_check); an other node where its EDS has
    // a writable event timer 0x1400:05.
    const eds::Entry* timer = n.eds->find(pr::kRpdoComm, pr::kCommEventTimer);
    const bool deadline = n.other < 0 || (timer != nullptr && timer->writable());
    if (deadline) w(pr::kRpdoComm, pr::kCommEventTimer, static_cast<std::uint32_t>(plan_.rpdo_timeout_ms), 2);
    w(pr::kRpdoComm, pr::kCommCobId, cob, 4);
    for (std::uint8_t e = 0; e < m.count; ++e) r(pr::kRpdoMap, static_cast<std::uint8_t>(e + 1), m.entries[e].encode(), 4);
    r(pr::kRpdoMap, 0, m.count, 1);
    r(pr::kRpdoComm, pr::kCommTransmissionType, 1, 1);
    if (deadline) r(pr::kRpdoComm, pr::kCommEventTimer, static_cast<std::uint32_t>(plan_.rpdo_timeout_ms), 2);
    r(pr::kRpdoComm, pr::kCommCobId, cob, 4);
  }
  if (n.joint >= 0) {
    w(cia402::kModesOfOperation, 0, static_cast<std::uint8_t>(n.mode), 1);
    r(cia402::kModesOfOperationDisplay, 0, static_cast<std::uint8_t>(n.mode), 1);
  }
}

std::int8_t RobotHardware::joint_mode(int joint) const noexcept {
  if (joint < 0 || static_cast<std::size_t>(joint) >= plan_.joints.size()) return 0;
  return nodes_[static_cast<std::size_t>(joint)].mode;
}

void RobotHardware::set_joint_mode(int joint, std::int8_t mode) {
  if (joint < 0 || static_cast<std::size_t>(joint) >= plan_.joints.size()) {
    throw std::runtime_error(plan_.source + ": set_joint_mode: no joint " + std::to_string(joint) + " (the plan has " +
                             std::to_string(plan_.joints.size()) + ")");
  }
  Node& n = nodes_[static_cast<std::size_t>(joint)];
  const std::string who = describe(n) + ": mode " + cia402::mode_name(n.mode) + " -> " + cia402::mode_name(mode);
  if (!cia402::is_cyclic_mode(mode)) {
    throw std::runtime_error(who + ": not a cyclic mode (CSP 8, CSV 9 or CST 10)");
  }
  if (active_) throw std::runtime_error(who + ": only while the drives are not active (deactivate() first)");
  if (!configured_) throw std::runtime_error(who + ": only after configure()");
  if (mode == n.mode) return;
  BusPlan next = plan_;
  next.joints[static_cast<std::size_t>(joint)].mode = mode;
  const bool fd = plan_.buses[static_cast<std::size_t>(n.bus)].fd();
  const bool offset = plan_.joints[static_cast<std::size_t>(joint)].torque_feedforward && mode != cia402::kModeCyclicSyncTorque;
  const pr::PdoSet pdos = pr::drive_pdos(fd, mode, offset);
  const std::vector<std::string> problems =
      check_node_description(*n.eds, pdos, NodeRole::kDrive, plan_.master_heartbeat_ms > 0, n.divider > 1, mode);
  if (!problems.empty()) {
    std::string all;
    for (const std::string& p : problems) all += (all.empty() ? "" : "; ") + p;
    throw std::runtime_error(who + ": " + n.eds->source + " does not allow it: " + all);
  }
  const std::vector<BusLoad> loads = compute_bus_loads(next);
  try {
    for (const std::string& warning : check_bus_loads(loads, next)) spdlog::warn("{}", warning);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(who + ": " + e.what());
  }
  const Node before = n;
  n.mode = mode;
  n.torque_offset = offset;
  n.pdos.rpdo = pdos.rpdo;
  std::vector<std::vector<SdoStep>> config(nodes_.size()), verify(nodes_.size());
  add_rpdo_and_mode(n, config[static_cast<std::size_t>(joint)], verify[static_cast<std::size_t>(joint)]);
  configured_ = false;  // until the drive has confirmed the new mapping and mode
  try {
    run_sdo_script(config);
    run_sdo_script(verify);
  } catch (const std::runtime_error& e) {
    n.mode = before.mode;
    n.pdos = before.pdos;
    n.torque_offset = before.torque_offset;
    throw std::runtime_error(who + " failed, configure() again: " + e.what());
  }
  plan_ = std::move(next);
  loads_ = loads;
  configured_ = true;
  spdlog::info("{}", who + " (RPDO1 remapped, 0x6061 read back)");
}

std::vector<std::int32_t> RobotHardware::read_position_counts() {
  if (active_) throw std::runtime_error(plan_.source + ": read_position_counts: only while the drives are not active");
  if (!configured_) throw std::runtime_error(plan_.source + ": read_position_counts: only after configure()");
  std::vector<std::vector<SdoStep>> read(nodes_.size());
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    if (nodes_[i].joint >= 0) read[i].push_back({SdoStep::Op::kRead, cia402::kPositionActual, 0, 0, 4, 0xFFFFFFFFU, "position actual"});
  }
  run_sdo_script(read);
  std::vector<std::int32_t> out(plan_.joints.size(), 0);
  for (const Node& n : nodes_) {
    if (n.joint >= 0) out[static_cast<std::size_t>(n.joint)] = static_cast<std::int32_t>(n.read_value);
  }
  return out;
}

void RobotHardware::configure() {
  configured_ = false;
  active_ = false;
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    // Only the function codes of the nodes (EMCY, TPDO1-3, SDO replies, heartbeat) reach us.
    const CanFilter filters[] = {{0x080, 0x780, false}, {0x180, 0x780, false}, {0x280, 0x780, false},
                                 {0x380, 0x780, false}, {0x580, 0x780, false}, {0x700, 0x780, false}};
    if (buses_[b]->set_filters(filters) != CanStatus::kOk) {
      throw std::runtime_error("bus '" + plan_.buses[b].name + "' (" + plan_.buses[b].interface + "): setting receive filters failed");
    }
    CanFrame f;
    while (buses_[b]->receive(f, std::chrono::nanoseconds(0)) == CanStatus::kOk) {
    }
  }
  // 1. NMT reset communication, wait for every boot-up message.
  for (Node& n : nodes_) n.booted = false;
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    if (buses_[b]->send(co::make_nmt(co::NmtCommand::kResetCommunication, 0)) != CanStatus::kOk) {
      throw std::runtime_error("bus '" + plan_.buses[b].name + "' (" + plan_.buses[b].interface + "): NMT reset could not be sent");
    }
  }
  const std::int64_t boot_deadline = now() + static_cast<std::int64_t>(plan_.boot_timeout_ms) * 1'000'000;
  for (;;) {
    receive_all(0);
    bool all = true;
    for (const Node& n : nodes_) all = all && n.booted;
    if (all) break;
    if (now() > boot_deadline) {
      std::string missing;
      for (const Node& n : nodes_) {
        if (!n.booted) missing += (missing.empty() ? "" : "; ") + describe(n);
      }
      throw std::runtime_error(plan_.source + ": no boot-up message within boot_timeout_ms = " +
                               std::to_string(plan_.boot_timeout_ms) + " ms from: " + missing);
    }
    wait_step();
  }
  // 2. Configure by SDO, 3. verify by reading everything back.
  std::vector<std::vector<SdoStep>> check(nodes_.size()), config(nodes_.size()), verify(nodes_.size());
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    const Node& n = nodes_[i];
    auto& c = config[i];
    auto& v = verify[i];
    auto w = [&](std::uint16_t idx, std::uint8_t sub, std::uint32_t val, std::uint32_t size) {
      c.push_back({SdoStep::Op::kWrite, idx, sub, val, static_cast<std::uint8_t>(size), 0xFFFFFFFFU, {}});
    };
    auto r = [&](std::uint16_t idx, std::uint8_t sub, std::uint32_t val, std::uint32_t size) {
      v.push_back({SdoStep::Op::kVerify, idx, sub, val, static_cast<std::uint8_t>(size), 0xFFFFFFFFU, {}});
    };
    add_identity_checks(n, check[i]);
    w(pr::kProducerHeartbeat, 0, static_cast<std::uint32_t>(plan_.heartbeat_producer_ms), 2);
    // Other nodes: the SYNC counter only where their EDS has it (divided ones must, eds_check).
    const eds::Entry* overflow = n.eds->find(pr::kSyncOverflow, 0);
    const bool sync_counter = n.other < 0 || (overflow != nullptr && overflow->writable());
    if (sync_counter) w(pr::kSyncOverflow, 0, pr::kSyncCounterOverflow, 1);
    for (int t = 0; t < 3; ++t) {
      const auto comm = static_cast<std::uint16_t>(pr::kTpdoComm + t);
      const auto map = static_cast<std::uint16_t>(pr::kTpdoMap + t);
      const std::uint32_t cob = co::tpdo_cob_id(t + 1, n.id);
      // Every TPDO the node has is disabled first; one its EDS does not list does not exist.
      if (t >= n.pdos.tpdo_count && n.eds->find(comm, pr::kCommCobId) == nullptr) continue;
      w(comm, pr::kCommCobId, co::kPdoInvalid | cob, 4);
      if (t >= n.pdos.tpdo_count) continue;
      const co::PdoMapping& m = n.pdos.tpdo[static_cast<std::size_t>(t)];
      w(map, 0, 0, 1);
      for (std::uint8_t e = 0; e < m.count; ++e) w(map, static_cast<std::uint8_t>(e + 1), m.entries[e].encode(), 4);
      w(map, 0, m.count, 1);
      w(comm, pr::kCommTransmissionType, static_cast<std::uint32_t>(n.divider), 1);
      // The SYNC start value (0x180x:06, optional in CiA 301) matters only for divided nodes.
      if (n.divider > 1) w(comm, pr::kCommSyncStart, static_cast<std::uint32_t>(n.phase + 1), 1);
      w(comm, pr::kCommCobId, cob, 4);
      for (std::uint8_t e = 0; e < m.count; ++e) r(map, static_cast<std::uint8_t>(e + 1), m.entries[e].encode(), 4);
      r(map, 0, m.count, 1);
      r(comm, pr::kCommTransmissionType, static_cast<std::uint32_t>(n.divider), 1);
      if (n.divider > 1) r(comm, pr::kCommSyncStart, static_cast<std::uint32_t>(n.phase + 1), 1);
      r(comm, pr::kCommCobId, cob, 4);
    }
    add_rpdo_and_mode(n, c, v);
    if (n.joint >= 0 && plan_.master_heartbeat_ms > 0) {
      // The drive watches the master: no master heartbeat for the consumer time → Fault.
      const std::uint32_t consumer = static_cast<std::uint32_t>(pr::kMasterNodeId) << 16 |
                                     static_cast<std::uint32_t>(plan_.master_heartbeat_timeout_ms);
      w(pr::kConsumerHeartbeat, 1, consumer, 4);
      w(pr::kAbortConnectionOption, 0, 1, 2);
      r(pr::kConsumerHeartbeat, 1, consumer, 4);
      r(pr::kAbortConnectionOption, 0, 1, 2);
    }
    if (n.joint >= 0) {
      w(cia402::kMaxTorque, 0, static_cast<std::uint32_t>(n.max_permille), 2);
      r(cia402::kMaxTorque, 0, static_cast<std::uint32_t>(n.max_permille), 2);
    }
    r(pr::kProducerHeartbeat, 0, static_cast<std::uint32_t>(plan_.heartbeat_producer_ms), 2);
    if (sync_counter) r(pr::kSyncOverflow, 0, pr::kSyncCounterOverflow, 1);
  }
  // 2. Device type and identity, 3. configure by SDO, 4. verify by reading everything back.
  run_sdo_script(check);
  for (const Node& n : nodes_) {
    const auto v = n.eds->vendor_id(), p = n.eds->product_code(), r = n.eds->revision();
    spdlog::info("{}: '{}' (vendor 0x{:08X}, product 0x{:08X}, revision 0x{:08X}) as {} says", describe(n),
                 n.device_name.empty() ? n.eds->device.product_name : n.device_name, v.value_or(0), p.value_or(0),
                 r.value_or(0), n.eds->source);
  }
  run_sdo_script(config);
  run_sdo_script(verify);
  // 5. Homing (incremental encoders): mode 6 by SDO, then back to the joint's mode.
  std::vector<std::vector<SdoStep>> homing(nodes_.size());
  bool any_homing = false;
  for (std::size_t i = 0; i < nodes_.size(); ++i) {
    const Node& n = nodes_[i];
    if (n.joint < 0) continue;
    const JointConfig& j = plan_.joints[static_cast<std::size_t>(n.joint)];
    if (j.homing_method == 0) continue;
    any_homing = true;
    auto& h = homing[i];
    const std::string what = "homing (method " + std::to_string(j.homing_method) + ")";
    auto w = [&](std::uint16_t idx, std::uint32_t val, std::uint8_t size) { h.push_back({SdoStep::Op::kWrite, idx, 0, val, size, 0xFFFFFFFFU, what}); };
    w(cia402::kHomingMethod, static_cast<std::uint8_t>(static_cast<std::int8_t>(j.homing_method)), 1);
    w(cia402::kHomeOffset, static_cast<std::uint32_t>(j.home_offset_counts), 4);
    // Speeds and acceleration where the plan gives them (joint side -> counts/s, counts/s²).
    auto counts = [&](double per_s) {
      return static_cast<std::uint32_t>(std::min(4294967295.0, std::round(per_s / j.scaling.rad_per_count())));
    };
    if (j.homing_speed_switch_rad_s > 0.0) {
      h.push_back({SdoStep::Op::kWrite, cia402::kHomingSpeeds, 1, counts(j.homing_speed_switch_rad_s), 4, 0xFFFFFFFFU, what});
    }
    if (j.homing_speed_zero_rad_s > 0.0) {
      h.push_back({SdoStep::Op::kWrite, cia402::kHomingSpeeds, 2, counts(j.homing_speed_zero_rad_s), 4, 0xFFFFFFFFU, what});
    }
    if (j.homing_acceleration_rad_s2 > 0.0) w(cia402::kHomingAcceleration, counts(j.homing_acceleration_rad_s2), 4);
    w(cia402::kModesOfOperation, static_cast<std::uint8_t>(cia402::kModeHoming), 1);
    for (std::uint16_t cw : {cia402::kCwShutdown, cia402::kCwSwitchOn, cia402::kCwEnableOperation,
                             static_cast<std::uint16_t>(cia402::kCwEnableOperation | cia402::kCwHomingStart)}) {
      w(cia402::kControlword, cw, 2);
    }
    h.push_back({SdoStep::Op::kWaitHoming, cia402::kStatusword, 0, static_cast<std::uint32_t>(j.homing_timeout_ms), 2, 0, what});
    w(cia402::kControlword, cia402::kCwShutdown, 2);
    w(cia402::kModesOfOperation, static_cast<std::uint8_t>(n.mode), 1);
    h.push_back({SdoStep::Op::kVerify, cia402::kModesOfOperationDisplay, 0, static_cast<std::uint8_t>(n.mode), 1,
                 0xFFFFFFFFU, {}});
  }
  if (any_homing) {
    // SYNC runs while the drives home (CiA 301 allows it in pre-operational; the nodes send no
    // PDOs there): a drive homes on its own, but the emulated ones move only on SYNC.
    run_sdo_script(homing, true);
    for (const Node& n : nodes_) {
      if (n.joint >= 0 && plan_.joints[static_cast<std::size_t>(n.joint)].homing_method != 0) {
        spdlog::info("{}: homed (method {}, position {} counts)", describe(n), plan_.joints[static_cast<std::size_t>(n.joint)].homing_method,
                     plan_.joints[static_cast<std::size_t>(n.joint)].home_offset_counts);
      }
    }
  }
  configured_ = true;
  spdlog::info("{}: {} nodes on {} buses configured and verified", plan_.source, nodes_.size(), buses_.size());
}

void RobotHardware::activate() {
  if (!configured_) throw std::runtime_error(plan_.source + ": activate() before configure()");
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    if (buses_[b]->send(co::make_nmt(co::NmtCommand::kStart, 0)) != CanStatus::kOk) {
      throw std::runtime_error("bus '" + plan_.buses[b].name + "': NMT start could not be sent");
    }
  }
  const std::int64_t t = now();
  for (Node& n : nodes_) {
    n.last_heartbeat_ns = t;
    n.heartbeat_timed_out = false;
    n.nmt = co::NmtState::kOperational;
    n.misses = 0;
    n.lost = false;
    n.pos_seen = false;
    n.data_seen = false;
    n.rpdo_sent = false;
    n.seq.set_goal(cia402::DriveSequencer::Goal::kOperationEnabled);
    // A drive may still be in the Fault it latched when the previous master fell silent (its RPDO
    // deadline or master-heartbeat reaction, e.g. after a watchdog restart of the daemon): this
    // new session resets it once. The request lapses at the drive's first non-Fault state, so a
    // fault arising later stays latched, and one whose cause persists fails the boot below.
    if (n.joint >= 0) n.seq.request_fault_reset();
  }
  active_ = true;
  HardwareState s = make_state();
  const std::vector<double> zero(plan_.joints.size(), 0.0);
  for (int c = 0; c < options_.activation_max_cycles; ++c) {
    (void)sync();
    wait_step();
    (void)read(s);
    (void)write(zero);
    bool all = true;
    for (std::size_t j = 0; j < plan_.joints.size(); ++j) all = all && s.drive_state[j] == cia402::State::kOperationEnabled;
    for (const OtherNodeData& d : s.nodes) all = all && d.valid;
    if (all && (!plan_.imu.present || s.imu_valid)) {
      spdlog::info("{}: all {} drives in Operation Enabled after {} cycles", plan_.source, plan_.joints.size(), c + 1);
      return;
    }
  }
  std::string bad;
  for (std::size_t j = 0; j < plan_.joints.size(); ++j) {
    if (s.drive_state[j] != cia402::State::kOperationEnabled) {
      bad += (bad.empty() ? "" : "; ") + describe(nodes_[j]) + " is " + cia402::to_string(s.drive_state[j]);
    }
  }
  const bool drives_bad = !bad.empty();
  for (const Node& n : nodes_) {
    if (n.other >= 0 && !s.nodes[static_cast<std::size_t>(n.other)].valid) {
      bad += (bad.empty() ? "" : "; ") + describe(n) + (n.heartbeat_timed_out ? " sends no heartbeat" : " sent no TPDO");
    }
  }
  active_ = false;
  throw std::runtime_error(plan_.source + (drives_bad ? ": drives not in Operation Enabled after " : ": nodes without data after ") +
                           std::to_string(options_.activation_max_cycles) + " cycles: " + bad);
}

void RobotHardware::deactivate() {
  if (!active_) return;
  for (Node& n : nodes_) n.seq.set_goal(cia402::DriveSequencer::Goal::kDisabled);
  HardwareState s = make_state();
  const std::vector<double> zero(plan_.joints.size(), 0.0);
  for (int c = 0; c < 50; ++c) {
    (void)sync();
    wait_step();
    (void)read(s);
    (void)write(zero);
    bool all = true;
    for (std::size_t j = 0; j < plan_.joints.size(); ++j) {
      all = all && s.drive_state[j] != cia402::State::kOperationEnabled && s.drive_state[j] != cia402::State::kQuickStopActive;
    }
    if (all) break;
  }
  for (std::size_t b = 0; b < buses_.size(); ++b) {
    (void)buses_[b]->send(co::make_nmt(co::NmtCommand::kEnterPreOperational, 0));
  }
  active_ = false;
}

}  // namespace comand::hal
