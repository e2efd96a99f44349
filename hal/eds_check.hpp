#pragma once
// Offline check of a device description against what the comand profile (hal/protocol.hpp) will
// do with the node at boot: device type by profile, identity present, enough PDOs, every mapped
// object present, PDO-mappable, of the right size and access, every object written at boot
// present and writable. Configuration time (bus plan loading, `comand --check`).

#include <string>
#include <vector>

#include "hal/eds.hpp"
#include "hal/protocol.hpp"

namespace comand::hal {

// kOther: any other node (plan key nodes): device type by the profile its EDS gives, no CiA 402
// objects, 0x1019 only where it is divided (its TPDOs need the SYNC counter).
enum class NodeRole : std::uint8_t { kDrive, kImu, kOther };
[[nodiscard]] const char* to_string(NodeRole r) noexcept;

// Every problem found, one sentence each naming the object and where the EDS defines it; empty
// if the description fits. divided: the node's rate divider is above 1 (its TPDOs need the SYNC
// start value 0x180x:06). mode: a drive's cyclic mode of operation (its 0x6502 bit must be set
// where the EDS has 0x6502).
[[nodiscard]] std::vector<std::string> check_node_description(const eds::DeviceDescription& d,
                                                              const protocol::PdoSet& pdos, NodeRole role,
                                                              bool master_heartbeat, bool divided,
                                                              std::int8_t mode = cia402::kModeCyclicSyncTorque);

}  // namespace comand::hal
