#include "hal/eds_check.hpp"

#include <cstdio>

namespace comand::hal {

const char* to_string(NodeRole r) noexcept {
  switch (r) {
    case NodeRole::kDrive: return "drive";
    case NodeRole::kImu: return "IMU";
    case NodeRole::kOther: return "other";
  }
  return "?";
}

namespace {

std::string obj(std::uint16_t index, std::uint8_t sub) {
  char b[16];
  std::snprintf(b, sizeof(b), "0x%04X:%02X", index, sub);
  return b;
}

struct Checker {
  const eds::DeviceDescription& d;
  bool divided = false;
  bool rpdo_deadline = true;  // drives: 0x1400:5 must be writable; other nodes: written where it is
  std::vector<std::string> problems;

  const eds::Entry* need(std::uint16_t index, std::uint8_t sub, const std::string& why) {
    const eds::Entry* e = d.find(index, sub);
    if (e == nullptr) problems.push_back("object " + obj(index, sub) + " is missing (" + why + ")");
    return e;
  }
  void writable(std::uint16_t index, std::uint8_t sub, const std::string& why) {
    const eds::Entry* e = need(index, sub, why);
    if (e != nullptr && !e->writable()) {
      problems.push_back("object " + obj(index, sub) + " '" + e->name + "' is " + eds::to_string(e->access) +
                         " at " + d.where(*e) + ", it must be writable (" + why + ")");
    }
  }
  void mappable(const canopen::PdoEntry& m, bool tpdo, int pdo) {
    const std::string why = std::string(tpdo ? "TPDO" : "RPDO") + std::to_string(pdo);
    const eds::Entry* e = need(m.index, m.subindex, "mapped into " + why);
    if (e == nullptr) return;
    const std::string name = "object " + obj(m.index, m.subindex) + " '" + e->name + "'";
    if (!e->pdo_mapping) {
      problems.push_back(name + " is not PDO-mappable (PDOMapping=0 at " + d.where(*e) + "), needed in " + why);
    }
    if (e->bits() != m.bits) {
      problems.push_back(name + " is " + eds::data_type_name(e->data_type) + " (" + std::to_string(e->bits()) +
                         " bits) at " + d.where(*e) + ", " + why + " maps " + std::to_string(m.bits) + " bits");
    }
    if (tpdo ? !e->readable() : !e->writable()) {
      problems.push_back(name + " is " + eds::to_string(e->access) + " at " + d.where(*e) + ", " + why +
                         (tpdo ? " needs it readable" : " needs it writable"));
    }
  }
  void pdo(bool tpdo, int k, const canopen::PdoMapping& m) {
    const auto comm = static_cast<std::uint16_t>((tpdo ? protocol::kTpdoComm : protocol::kRpdoComm) + k);
    const auto map = static_cast<std::uint16_t>((tpdo ? protocol::kTpdoMap : protocol::kRpdoMap) + k);
    const std::string why = std::string("configuring ") + (tpdo ? "TPDO" : "RPDO") + std::to_string(k + 1);
    writable(comm, protocol::kCommCobId, why);
    writable(comm, protocol::kCommTransmissionType, why);
    if (tpdo && divided) writable(comm, protocol::kCommSyncStart, why + " (SYNC start value of a divided node)");
    if (!tpdo && rpdo_deadline) writable(comm, protocol::kCommEventTimer, why + " (RPDO deadline)");
    writable(map, 0, why);
    for (std::uint8_t e = 0; e < m.count; ++e) writable(map, static_cast<std::uint8_t>(e + 1), why);
    for (std::uint8_t e = 0; e < m.count; ++e) mappable(m.entries[e], tpdo, k + 1);
  }
};

}  // namespace

std::vector<std::string> check_node_description(const eds::DeviceDescription& d, const protocol::PdoSet& pdos,
                                                NodeRole role, bool master_heartbeat, bool divided, std::int8_t mode) {
  Checker c{d, divided, role != NodeRole::kOther, {}};
  if (const eds::Entry* e = c.need(protocol::kDeviceType, 0, "device type, checked at boot")) {
    const auto v = d.value(protocol::kDeviceType, 0);
    if (!v) {
      c.problems.push_back("object 0x1000:00 has no DefaultValue at " + d.where(*e));
    } else if (role == NodeRole::kDrive && (*v & 0xFFFFU) != 402U) {
      char b[160];
      std::snprintf(b, sizeof(b), "device type 0x1000 = 0x%08llX at %s is profile %llu, a drive needs profile 402 (CiA 402)",
                    static_cast<unsigned long long>(*v), d.where(*e).c_str(), static_cast<unsigned long long>(*v & 0xFFFFU));
      c.problems.emplace_back(b);
    }
  }
  if (!d.vendor_id()) c.problems.push_back("no vendor-ID (0x1018:01 or [DeviceInfo] VendorNumber): the identity cannot be checked at boot");
  if (!d.product_code()) c.problems.push_back("no product code (0x1018:02 or [DeviceInfo] ProductNumber): the identity cannot be checked at boot");
  if (d.tpdo_count() < pdos.tpdo_count) {
    c.problems.push_back("offers " + std::to_string(d.tpdo_count()) + " TPDOs, the plan needs " + std::to_string(pdos.tpdo_count));
  }
  if (d.rpdo_count() < pdos.rpdo_count) {
    c.problems.push_back("offers " + std::to_string(d.rpdo_count()) + " RPDOs, the plan needs " + std::to_string(pdos.rpdo_count));
  }
  for (int k = 0; k < pdos.tpdo_count && k < d.tpdo_count(); ++k) c.pdo(true, k, pdos.tpdo[static_cast<std::size_t>(k)]);
  if (pdos.rpdo_count > 0 && d.rpdo_count() > 0) c.pdo(false, 0, pdos.rpdo);
  c.writable(protocol::kProducerHeartbeat, 0, "heartbeat producer time, written at boot");
  if (role != NodeRole::kOther || divided) c.writable(protocol::kSyncOverflow, 0, "SYNC counter overflow, written at boot");
  if (role == NodeRole::kDrive) {
    c.writable(cia402::kModesOfOperation, 0, "mode of operation, written at boot");
    (void)c.need(cia402::kModesOfOperationDisplay, 0, "mode of operation display, read back at boot");
    c.writable(cia402::kMaxTorque, 0, "max torque, written at boot");
    if (const eds::Entry* e = d.find(cia402::kSupportedModes, 0)) {
      const auto modes = d.value(cia402::kSupportedModes, 0);
      const std::uint32_t bit = cia402::supported_mode_bit(mode);
      if (modes && (*modes & bit) == 0) {
        char b[200];
        std::snprintf(b, sizeof(b), "supported drive modes 0x6502 = 0x%08llX at %s has no %s (bit %d), the plan's mode for this drive",
                      static_cast<unsigned long long>(*modes), d.where(*e).c_str(), cia402::mode_name(mode), mode - 1);
        c.problems.emplace_back(b);
      }
    }
    if (master_heartbeat) {
      c.writable(protocol::kConsumerHeartbeat, 1, "consumer heartbeat of the master, written at boot");
      c.writable(protocol::kAbortConnectionOption, 0, "reaction to a lost master heartbeat, written at boot");
    }
  }
  return c.problems;
}

}  // namespace comand::hal
