#include "hal/bus_plan.hpp"

#include "hal/calibration.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "hal/can_frame.hpp"
#include "hal/eds_check.hpp"
#include "hal/protocol.hpp"

namespace comand::hal {
namespace {

[[noreturn]] void fail(const std::string& source, const std::string& key, const std::string& value,
                       const std::string& expected) {
  throw std::runtime_error(source + ": key '" + key + "'" +
                           (value.empty() ? std::string(" is missing") : " = '" + value + "'") +
                           ": expected " + expected);
}

std::string text(const YAML::Node& n) {
  if (!n.IsDefined() || n.IsNull()) return "";
  if (n.IsScalar()) return n.Scalar();
  std::ostringstream os;
  os << n;
  return os.str();
}

double get_double(const YAML::Node& parent, const std::string& key, const std::string& path,
                  const std::string& source, double lo, double hi, const double* fallback) {
  const YAML::Node n = parent[key];
  if (!n.IsDefined() || n.IsNull()) {
    if (fallback != nullptr) return *fallback;
    fail(source, path + key, "", "a number in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  double v = 0;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    fail(source, path + key, text(n), "a number");
  }
  if (!std::isfinite(v) || v < lo || v > hi) {
    fail(source, path + key, text(n), "a number in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return v;
}

int get_int(const YAML::Node& parent, const std::string& key, const std::string& path,
            const std::string& source, int lo, int hi, const int* fallback) {
  const YAML::Node n = parent[key];
  if (!n.IsDefined() || n.IsNull()) {
    if (fallback != nullptr) return *fallback;
    fail(source, path + key, "", "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  long long v = 0;
  try {
    v = n.as<long long>();
  } catch (const YAML::Exception&) {
    fail(source, path + key, text(n), "an integer");
  }
  if (v < lo || v > hi) {
    fail(source, path + key, text(n), "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return static_cast<int>(v);
}

std::string get_string(const YAML::Node& parent, const std::string& key, const std::string& path,
                       const std::string& source) {
  const YAML::Node n = parent[key];
  if (!n.IsDefined() || n.IsNull() || !n.IsScalar() || n.Scalar().empty()) {
    fail(source, path + key, text(n), "a non-empty string");
  }
  return n.Scalar();
}

int divider(const YAML::Node& parent, const std::string& path, const std::string& source) {
  const int one = 1;
  const int d = get_int(parent, "rate_divider", path, source, 1, protocol::kSyncCounterOverflow, &one);
  if (protocol::kSyncCounterOverflow % d != 0) {
    fail(source, path + "rate_divider", std::to_string(d),
         "a divisor of the SYNC counter overflow 240 (1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 16, 20, ...)");
  }
  return d;
}

// sync_phase values from the plan, -1 where absent: per joint, the IMU, per node of role other.
struct FixedPhases {
  std::vector<int> joints;
  int imu = -1;
  std::vector<int> nodes;
};
void assign_phases(BusPlan& plan, const FixedPhases& fixed);

// The optional key 'sync_phase' of a node with rate_divider n: its SYNC slot 0..n-1 (the node's
// PDOs travel in the cycles whose SYNC counter c has (c - 1) mod n = sync_phase). -1 if absent:
// plan_phases() chooses it.
int sync_phase(const YAML::Node& parent, const std::string& path, const std::string& source, int divider) {
  if (!parent["sync_phase"].IsDefined()) return -1;
  const int p = get_int(parent, "sync_phase", path, source, 0, protocol::kSyncCounterOverflow - 1, nullptr);
  if (p >= divider) {
    fail(source, path + "sync_phase", std::to_string(p),
         "a SYNC slot 0.." + std::to_string(divider - 1) + " (the node's rate_divider is " + std::to_string(divider) + ")");
  }
  return p;
}

// The optional key 'role' of a joint (drive) or the IMU (imu): it may only confirm where the
// node is listed.
void check_role(const YAML::Node& parent, const std::string& path, const std::string& source, const std::string& role,
                const std::string& listed) {
  if (!parent["role"].IsDefined()) return;
  const std::string r = get_string(parent, "role", path, source);
  if (r != role) fail(source, path + "role", r, "'" + role + "' for a node listed under '" + listed + "' (other nodes go under 'nodes' with role: other)");
}

// "0xIIII:SS" (hex index and sub-index) of a TPDO entry.
bool parse_object(const std::string& s, std::uint16_t& index, std::uint8_t& sub) {
  unsigned i = 0, k = 0;
  char tail = 0;
  if (std::sscanf(s.c_str(), "0x%4x:%2x%c", &i, &k, &tail) != 2) return false;
  if (s.size() != 9 && s.size() != 8) return false;
  index = static_cast<std::uint16_t>(i);
  sub = static_cast<std::uint8_t>(k);
  return true;
}

// The range of values of an EDS data type (8, 16, 32-bit integers, REAL32).
void type_range(std::uint16_t type, unsigned bits, double& lo, double& hi) {
  switch (type) {
    case eds::type::kInteger8:
    case eds::type::kInteger16:
    case eds::type::kInteger32:
      lo = -std::ldexp(1.0, static_cast<int>(bits) - 1);
      hi = std::ldexp(1.0, static_cast<int>(bits) - 1) - 1.0;
      return;
    case eds::type::kReal32:
      lo = -3.4028234663852886e38;
      hi = 3.4028234663852886e38;
      return;
    default:
      lo = 0.0;
      hi = std::ldexp(1.0, static_cast<int>(bits)) - 1.0;
      return;
  }
}

bool is_signed_type(std::uint16_t type) {
  return type == eds::type::kInteger8 || type == eds::type::kInteger16 || type == eds::type::kInteger32;
}

// An EDS integer (LowLimit, HighLimit, DefaultValue) as a number of the entry's type: negative
// decimals as written, a hex value of a signed type read as its two's complement bits.
std::optional<double> eds_number(const std::string& text, std::uint16_t type, unsigned bits) {
  if (text.empty()) return std::nullopt;
  if (type == eds::type::kReal32) {
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    if (end == text.c_str()) return std::nullopt;
    return v;
  }
  const auto v = eds::parse_integer(text);
  if (!v) return std::nullopt;
  if (!is_signed_type(type)) return static_cast<double>(bits >= 64 ? *v : (*v & ((std::uint64_t{1} << bits) - 1U)));
  const auto s = static_cast<std::int64_t>(*v);
  if (s >= 0 && bits < 64 && s >= (std::int64_t{1} << (bits - 1)) && s < (std::int64_t{1} << bits)) {
    return static_cast<double>(s - (std::int64_t{1} << bits));
  }
  return static_cast<double>(s);
}

// The object list of one PDO of an other node (a TPDO of `tpdos`, or `rpdo`): every entry a
// "0xIIII:SS" the node's EDS has, of 8, 16 or 32 bits, appended to `m`; `entry` is called for each
// right after it was checked (its own checks may fail the plan there), then the PDO's length is
// checked against the bus (8 bytes classic, 64 FD). `pdo` ("TPDO"/"RPDO") and `example` name them.
template <typename OnEntry>
void parse_pdo_objects(const YAML::Node& list, const std::string& path, const std::string& source,
                       const eds::DeviceDescription& d, bool fd, const char* pdo, const char* example,
                       canopen::PdoMapping& m, OnEntry&& entry) {
  unsigned bits = 0;
  for (std::size_t e = 0; e < list.size(); ++e) {
    const std::string epath = path + "[" + std::to_string(e) + "]";
    const std::string obj = list[e].IsScalar() ? list[e].Scalar() : text(list[e]);
    std::uint16_t index = 0;
    std::uint8_t sub = 0;
    if (!parse_object(obj, index, sub)) {
      fail(source, epath, obj, std::string("an object \"0xIIII:SS\" (hex index and sub-index, e.g. \"") + example + "\")");
    }
    const eds::Entry* found = d.find(index, sub);
    if (found == nullptr) fail(source, epath, obj, "an object of " + d.source + " (it has no " + obj + ")");
    const unsigned b = found->bits();
    if (b != 8 && b != 16 && b != 32) {
      fail(source, epath, obj, std::string("an object of 8, 16 or 32 bits (") + d.source + " gives it type " +
                                   eds::data_type_name(found->data_type) + ")");
    }
    entry(*found, obj, epath, index, sub, b);
    m.entries[m.count++] = canopen::PdoEntry{index, sub, static_cast<std::uint8_t>(b)};
    bits += b;
  }
  if (bits > (fd ? 512U : 64U)) {
    fail(source, path, text(list), std::string("at most ") + (fd ? "64" : "8") + " bytes in one " + pdo + " on a " +
                                       (fd ? "CAN FD" : "classic") + " bus (these are " + std::to_string(bits / 8) + ")");
  }
}

// EDS/DCF files of one plan, each parsed once; paths relative to the plan's folder.
class EdsCache {
 public:
  explicit EdsCache(const std::string& source) : dir_(std::filesystem::path(source).parent_path()) {}
  std::shared_ptr<const eds::DeviceDescription> get(const YAML::Node& parent, const std::string& key,
                                                    const std::string& path, const std::string& source) {
    const std::string rel = get_string(parent, key, path, source);
    const std::filesystem::path file = std::filesystem::path(rel).is_absolute() ? std::filesystem::path(rel) : dir_ / rel;
    auto it = cache_.find(file.string());
    if (it != cache_.end()) return it->second;
    try {
      auto d = std::make_shared<const eds::DeviceDescription>(eds::load(file));
      cache_.emplace(file.string(), d);
      return d;
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(source + ": key '" + path + key + "' = '" + rel + "': " + e.what());
    }
  }

 private:
  std::filesystem::path dir_;
  std::map<std::string, std::shared_ptr<const eds::DeviceDescription>> cache_;
};

// The node's description must fit what the profile does with it at boot.
void check_description(const BusPlan& plan, const std::string& who, int bus, int node, const eds::DeviceDescription& d,
                       NodeRole role, int divider, const protocol::PdoSet& pdos, std::int8_t mode) {
  const std::vector<std::string> problems = check_node_description(d, pdos, role, plan.master_heartbeat_ms > 0, divider > 1, mode);
  const std::string head = plan.source + ": " + who + " (" + to_string(role) + ", bus '" +
                           plan.buses[static_cast<std::size_t>(bus)].name + "' node " + std::to_string(node) + "): " + d.source;
  if (!problems.empty()) {
    std::string all;
    for (const std::string& p : problems) all += (all.empty() ? "" : "; ") + p;
    throw std::runtime_error(head + " does not fit the plan: " + all);
  }
  if (d.commissioning.node_id != 0 && d.commissioning.node_id != node) {
    throw std::runtime_error(head + ": the DCF is for node " + std::to_string(d.commissioning.node_id) +
                             " ([DeviceComissioning] NodeID), the plan puts it at node " + std::to_string(node));
  }
}

void check_description(const BusPlan& plan, const std::string& who, int bus, int node,
                       const eds::DeviceDescription& d, NodeRole role, int divider,
                       std::int8_t mode = cia402::kModeCyclicSyncTorque, bool torque_offset = false) {
  if (role == NodeRole::kOther) return;  // other nodes: their own PDO set (below)
  const bool fd = plan.buses[static_cast<std::size_t>(bus)].fd();
  const protocol::PdoSet pdos = role == NodeRole::kDrive ? protocol::drive_pdos(fd, mode, torque_offset) : protocol::imu_pdos(fd);
  check_description(plan, who, bus, node, d, role, divider, pdos, mode);
}

}  // namespace

protocol::PdoSet other_node_pdos(const OtherNodeConfig& c) {
  protocol::PdoSet s;
  for (std::size_t t = 0; t < c.tpdos.size() && t < s.tpdo.size(); ++t) s.tpdo[t] = c.tpdos[t];
  s.tpdo_count = static_cast<std::uint8_t>(std::min(c.tpdos.size(), s.tpdo.size()));
  s.rpdo = c.rpdo;
  s.rpdo_count = c.rpdo.count > 0 ? 1 : 0;
  return s;
}

std::uint32_t encode_output(std::uint16_t data_type, double value) noexcept {
  if (data_type == eds::type::kReal32) {
    const auto f = static_cast<float>(value);
    std::uint32_t v = 0;
    static_assert(sizeof(f) == sizeof(v));
    std::memcpy(&v, &f, sizeof(v));
    return v;
  }
  if (!std::isfinite(value)) return 0;
  const double r = std::round(value);
  if (is_signed_type(data_type)) return static_cast<std::uint32_t>(static_cast<std::int32_t>(std::clamp(r, -2147483648.0, 2147483647.0)));
  return static_cast<std::uint32_t>(std::clamp(r, 0.0, 4294967295.0));
}

OutputTarget resolve_output(const BusPlan& plan, const std::string& node, const std::string& object, double value) {
  OutputTarget t;
  for (std::size_t k = 0; k < plan.nodes.size(); ++k) {
    if (plan.nodes[k].name == node) t.node = static_cast<int>(k);
  }
  if (t.node < 0) {
    std::string known;
    for (const OtherNodeConfig& c : plan.nodes) {
      if (!c.outputs.empty()) known += (known.empty() ? "" : ", ") + c.name;
    }
    std::string why = "no node '" + node + "' of role other in " + plan.source;
    for (const JointConfig& j : plan.joints) {
      if (j.name == node) why = "'" + node + "' is a drive (role drive), not a node of role other with outputs";
    }
    if (plan.imu.present && plan.imu.name == node) why = "'" + node + "' is the IMU, not a node of role other with outputs";
    throw std::invalid_argument(why + " (nodes with outputs: " + (known.empty() ? "none" : known) + ")");
  }
  const OtherNodeConfig& c = plan.nodes[static_cast<std::size_t>(t.node)];
  std::string mapped;
  for (const OtherNodeConfig::Output& o : c.outputs) mapped += (mapped.empty() ? "" : ", ") + o.object;
  if (mapped.empty()) mapped = "none";
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  if (!parse_object(object, index, sub)) {
    throw std::invalid_argument("node " + node + ": '" + object + "' is not an object \"0xIIII:SS\" (its outputs: " + mapped + ")");
  }
  const eds::Entry* e = c.eds->find(index, sub);
  if (e == nullptr) {
    throw std::invalid_argument("node " + node + ": " + c.eds->source + " has no object " + object + " (its outputs: " + mapped + ")");
  }
  if (!e->writable()) {
    throw std::invalid_argument("node " + node + ": object " + object + " '" + e->name + "' is read-only (" +
                                eds::to_string(e->access) + " at " + c.eds->where(*e) + "), an output must be writable");
  }
  for (std::size_t i = 0; i < c.outputs.size(); ++i) {
    if (c.outputs[i].index == index && c.outputs[i].sub == sub) t.output = static_cast<int>(i);
  }
  if (t.output < 0) {
    throw std::invalid_argument("node " + node + ": object " + object + " '" + e->name + "' is not mapped in the node's rpdo in " +
                                plan.source + " (its outputs: " + mapped + ")");
  }
  const OtherNodeConfig::Output& o = c.outputs[static_cast<std::size_t>(t.output)];
  char range[96];
  std::snprintf(range, sizeof(range), "[%.9g, %.9g]", o.min, o.max);
  const std::string what = "node " + node + ": output " + object + " '" + o.name + "' (" + eds::data_type_name(o.data_type) + ")";
  char given[40];
  std::snprintf(given, sizeof(given), "%.9g", value);
  if (!std::isfinite(value)) throw std::invalid_argument(what + ": value " + given + " is not a finite number");
  if (o.data_type != eds::type::kReal32 && value != std::floor(value)) {
    throw std::invalid_argument(what + ": value " + given + " is not an integer");
  }
  if (value < o.min || value > o.max) {
    throw std::invalid_argument(what + ": value " + given + " is out of range " + range);
  }
  t.value = value;
  t.raw = encode_output(o.data_type, value);
  return t;
}

int BusPlan::bus_index(const std::string& name) const noexcept {
  for (std::size_t i = 0; i < buses.size(); ++i) {
    if (buses[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

BusPlan parse_bus_plan(const std::string& yaml_text, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(source + ": YAML syntax error: " + e.what());
  }
  if (!root.IsMap()) fail(source, "(root)", text(root), "a mapping with keys buses, joints");
  BusPlan plan;
  plan.source = source;
  const double rate_default = 1000.0;
  plan.cycle_rate_hz = get_double(root, "cycle_rate_hz", "", source, 1.0, 10000.0, &rate_default);
  const BusPlan d;
  plan.heartbeat_producer_ms = get_int(root, "heartbeat_producer_ms", "", source, 1, 65535, &d.heartbeat_producer_ms);
  plan.heartbeat_timeout_ms = get_int(root, "heartbeat_timeout_ms", "", source, 1, 65535, &d.heartbeat_timeout_ms);
  if (plan.heartbeat_timeout_ms <= plan.heartbeat_producer_ms) {
    fail(source, "heartbeat_timeout_ms", std::to_string(plan.heartbeat_timeout_ms),
         "more than heartbeat_producer_ms (" + std::to_string(plan.heartbeat_producer_ms) + ")");
  }
  plan.rpdo_timeout_ms = get_int(root, "rpdo_timeout_ms", "", source, 1, 65535, &d.rpdo_timeout_ms);
  plan.master_heartbeat_ms = get_int(root, "master_heartbeat_ms", "", source, 0, 65535, &d.master_heartbeat_ms);
  plan.master_heartbeat_timeout_ms =
      get_int(root, "master_heartbeat_timeout_ms", "", source, 0, 65535, &d.master_heartbeat_timeout_ms);
  if (plan.master_heartbeat_ms > 0 && plan.master_heartbeat_timeout_ms <= plan.master_heartbeat_ms) {
    fail(source, "master_heartbeat_timeout_ms", std::to_string(plan.master_heartbeat_timeout_ms),
         "more than master_heartbeat_ms (" + std::to_string(plan.master_heartbeat_ms) + ")");
  }
  plan.tpdo_miss_limit = get_int(root, "tpdo_miss_limit", "", source, 1, 1000, &d.tpdo_miss_limit);
  plan.sdo_timeout_ms = get_int(root, "sdo_timeout_ms", "", source, 1, 10000, &d.sdo_timeout_ms);
  plan.sdo_retries = get_int(root, "sdo_retries", "", source, 0, 10, &d.sdo_retries);
  EdsCache eds_files(source);
  const std::shared_ptr<const eds::DeviceDescription> drive_eds =
      root["drive_eds"].IsDefined() ? eds_files.get(root, "drive_eds", "", source) : eds::generic_drive();
  const std::shared_ptr<const eds::DeviceDescription> imu_eds =
      root["imu_eds"].IsDefined() ? eds_files.get(root, "imu_eds", "", source) : eds::generic_imu();
  plan.boot_timeout_ms = get_int(root, "boot_timeout_ms", "", source, 1, 60000, &d.boot_timeout_ms);

  const YAML::Node buses = root["buses"];
  if (!buses.IsSequence() || buses.size() == 0) fail(source, "buses", text(buses), "a non-empty list of buses");
  std::set<std::string> names;
  for (std::size_t i = 0; i < buses.size(); ++i) {
    const std::string path = "buses[" + std::to_string(i) + "].";
    BusConfig b;
    b.name = get_string(buses[i], "name", path, source);
    b.interface = get_string(buses[i], "interface", path, source);
    b.bitrate = get_double(buses[i], "bitrate", path, source, 10e3, 1e6, nullptr);
    const double zero = 0.0;
    b.data_bitrate = get_double(buses[i], "data_bitrate", path, source, 0.0, 12e6, &zero);
    if (b.data_bitrate > 0.0 && b.data_bitrate < b.bitrate) {
      fail(source, path + "data_bitrate", text(buses[i]["data_bitrate"]),
           "0 (classic CAN) or at least the nominal bitrate " + std::to_string(b.bitrate));
    }
    if (!names.insert(b.name).second) fail(source, path + "name", b.name, "a unique bus name");
    plan.buses.push_back(b);
  }

  const YAML::Node joints = root["joints"];
  if (!joints.IsSequence() || joints.size() == 0) fail(source, "joints", text(joints), "a non-empty list of joints");
  std::set<std::string> joint_names;
  std::set<std::pair<int, int>> nodes;  // (bus, node)
  FixedPhases fixed;
  for (std::size_t i = 0; i < joints.size(); ++i) {
    const YAML::Node j = joints[i];
    const std::string path = "joints[" + std::to_string(i) + "].";
    JointConfig c;
    c.name = get_string(j, "name", path, source);
    check_role(j, path, source, "drive", "joints");
    if (!joint_names.insert(c.name).second) fail(source, path + "name", c.name, "a unique joint name");
    const std::string bus = get_string(j, "bus", path, source);
    c.bus = plan.bus_index(bus);
    if (c.bus < 0) fail(source, path + "bus", bus, "the name of a bus listed under 'buses'");
    c.node = static_cast<std::uint8_t>(get_int(j, "node", path, source, 1, 127, nullptr));
    if (!nodes.insert({c.bus, c.node}).second) {
      fail(source, path + "node", std::to_string(c.node), "a node id not used by another node on bus " + bus);
    }
    c.eds = j["eds"].IsDefined() ? eds_files.get(j, "eds", path, source) : drive_eds;
    // Scaling from the config, else from the drive's EDS/DCF (CiA 402 0x6091 gear ratio, 0x608F
    // position encoder resolution, 0x6076 motor rated torque in mN m) where it gives them.
    auto ratio = [&](std::uint16_t idx) -> std::optional<double> {
      const auto a = c.eds->value(idx, 1), b = c.eds->value(idx, 2);
      if (!a || !b || *a == 0 || *b == 0) return std::nullopt;
      return static_cast<double>(*a) / static_cast<double>(*b);
    };
    const std::optional<double> eds_gear = ratio(0x6091);
    const std::optional<double> eds_counts = ratio(0x608F);
    c.scaling.gear_ratio = get_double(j, "gear_ratio", path, source, 1e-3, 1e5, eds_gear ? &*eds_gear : nullptr);
    c.scaling.counts_per_rev = get_double(j, "encoder_counts_per_rev", path, source, 1.0, 1e9, eds_counts ? &*eds_counts : nullptr);
    const int dir = get_int(j, "direction", path, source, -1, 1, nullptr);
    if (dir == 0) fail(source, path + "direction", "0", "+1 or -1");
    c.scaling.direction = dir;
    const double zero = 0.0;
    c.scaling.offset_rad = get_double(j, "offset_rad", path, source, -10.0, 10.0, &zero);
    std::optional<double> eds_rated;
    if (const auto mnm = c.eds->value(cia402::kMotorRatedTorque, 0); mnm && *mnm > 0) {
      eds_rated = static_cast<double>(*mnm) * 1e-3 * c.scaling.gear_ratio;  // motor side -> joint side
    }
    c.scaling.rated_torque_nm = get_double(j, "rated_torque_nm", path, source, 1e-3, 1e4, eds_rated ? &*eds_rated : nullptr);
    const double max_default = c.scaling.rated_torque_nm;
    c.max_torque_nm = get_double(j, "max_torque_nm", path, source, 0.0, 32.0 * c.scaling.rated_torque_nm, &max_default);
    c.rate_divider = divider(j, path, source);
    fixed.joints.push_back(sync_phase(j, path, source, c.rate_divider));
    if (j["mode"].IsDefined()) {
      const std::string mode = get_string(j, "mode", path, source);
      if (mode == "cst") {
        c.mode = cia402::kModeCyclicSyncTorque;
      } else if (mode == "csv") {
        c.mode = cia402::kModeCyclicSyncVelocity;
      } else if (mode == "csp") {
        c.mode = cia402::kModeCyclicSyncPosition;
      } else {
        fail(source, path + "mode", mode, "cst (cyclic synchronous torque), csv (velocity) or csp (position)");
      }
    }
    if (const YAML::Node ff = j["torque_feedforward"]; ff.IsDefined()) {
      bool on = false;
      if (!ff.IsScalar() || !YAML::convert<bool>::decode(ff, on)) fail(source, path + "torque_feedforward", text(ff), "true or false");
      if (on && c.mode == cia402::kModeCyclicSyncTorque) {
        fail(source, path + "torque_feedforward", "true", "false for a CST joint (the torque is its target already; it is for mode csp or csv)");
      }
      c.torque_feedforward = on;
      // The offset goes into RPDO1: the drive's description must have it (checked here rather
      // than among the RPDO problems below, to say what to do about it).
      if (on) {
        const eds::Entry* e = c.eds->find(cia402::kTorqueOffset, 0);
        std::string why;
        if (e == nullptr) {
          why = "has no torque offset 0x60B2:00";
        } else if (!e->pdo_mapping) {
          why = "has the torque offset 0x60B2:00 not PDO-mappable (PDOMapping=0 at " + c.eds->where(*e) + ")";
        } else if (!e->writable()) {
          why = "has the torque offset 0x60B2:00 " + std::string(eds::to_string(e->access)) + " at " + c.eds->where(*e);
        } else if (e->bits() != 16) {
          why = "has the torque offset 0x60B2:00 as " + std::string(eds::data_type_name(e->data_type)) + " at " +
                c.eds->where(*e) + " (CiA 402: INTEGER16)";
        }
        if (!why.empty()) {
          fail(source, path + "torque_feedforward", "true",
               "false for joint " + c.name + " (bus '" + bus + "' node " + std::to_string(c.node) + "): its description " +
                   c.eds->source + " " + why + ", RPDO1 cannot carry the feed-forward; set torque_feedforward: false (the " +
                   cia402::mode_name(c.mode) + " loop of the drive then builds the whole torque) or give the joint the EDS/DCF "
                   "of a drive with an RPDO-mappable, writable INTEGER16 0x60B2");
        }
      }
    }
    if (const YAML::Node h = j["homing"]; h.IsDefined() && !h.IsNull()) {
      if (!h.IsMap()) fail(source, path + "homing", text(h), "a mapping {method, offset_counts, timeout_ms}");
      const std::string hp = path + "homing.";
      c.homing_method = get_int(h, "method", hp, source, -128, 127, nullptr);
      if (c.homing_method == 0) fail(source, hp + "method", "0", "a CiA 402 homing method (1..37, or a vendor's negative one)");
      // CiA 402-2 0x6098: 1..14, 17..30, 33..35, 37 are defined, negative values are the vendor's.
      const int m = c.homing_method;
      if (m == 15 || m == 16 || m == 31 || m == 32 || m == 36 || m > 37) {
        fail(source, hp + "method", std::to_string(m),
             "a CiA 402 homing method: " + std::to_string(m) +
                 " is reserved by CiA 402-2 (defined: 1..14, 17..30, 33..35, 37; negative: the vendor's)");
      }
      const int no_offset = 0, five_s = 5000;
      c.home_offset_counts = get_int(h, "offset_counts", hp, source, -2147483647, 2147483647, &no_offset);
      c.homing_timeout_ms = get_int(h, "timeout_ms", hp, source, 1, 600000, &five_s);
      for (auto [idx, what] : {std::pair<std::uint16_t, const char*>{cia402::kHomingMethod, "homing method"},
                               {cia402::kHomeOffset, "home offset"}}) {
        const eds::Entry* e = c.eds->find(idx, 0);
        if (e == nullptr || !e->writable()) {
          char b[160];
          std::snprintf(b, sizeof(b), "a drive whose EDS has a writable %s 0x%04X (%s has %s)", what, idx, c.eds->source.c_str(),
                        e == nullptr ? "none" : "it read-only");
          fail(source, hp + "method", std::to_string(c.homing_method), b);
        }
      }
      const double none = 0.0;
      c.homing_speed_switch_rad_s = get_double(h, "speed_switch_rad_s", hp, source, 0.0, 100.0, &none);
      c.homing_speed_zero_rad_s = get_double(h, "speed_zero_rad_s", hp, source, 0.0, 100.0, &none);
      c.homing_acceleration_rad_s2 = get_double(h, "acceleration_rad_s2", hp, source, 0.0, 10000.0, &none);
      for (auto [key, value, idx, sub] : {std::tuple<const char*, double, std::uint16_t, std::uint8_t>{
                                              "speed_switch_rad_s", c.homing_speed_switch_rad_s, cia402::kHomingSpeeds, 1},
                                          {"speed_zero_rad_s", c.homing_speed_zero_rad_s, cia402::kHomingSpeeds, 2},
                                          {"acceleration_rad_s2", c.homing_acceleration_rad_s2, cia402::kHomingAcceleration, 0}}) {
        if (value == 0.0) continue;
        const eds::Entry* e = c.eds->find(idx, sub);
        if (e == nullptr || !e->writable()) {
          char obj[16];
          std::snprintf(obj, sizeof(obj), "0x%04X:%02X", idx, sub);
          fail(source, hp + key, text(h[key]),
               std::string("a drive whose EDS has a writable ") + obj + " (" + c.eds->source + " has " +
                   (e == nullptr ? "none" : "it read-only") + "), or no " + key + " (the drive's own value)");
        }
      }
      const auto modes = c.eds->value(cia402::kSupportedModes, 0);
      if (modes && ((*modes >> 5) & 1U) == 0) {
        fail(source, hp + "method", std::to_string(c.homing_method),
             "a drive with homing mode (0x6502 bit 5; " + c.eds->source + " says it has none)");
      }
    }
    c.sdo_timeout_ms = get_int(j, "sdo_timeout_ms", path, source, 1, 10000, &plan.sdo_timeout_ms);
    c.sdo_retries = get_int(j, "sdo_retries", path, source, 0, 10, &plan.sdo_retries);
    plan.joints.push_back(c);
  }

  const YAML::Node imu = root["imu"];
  if (imu.IsDefined() && !imu.IsNull()) {
    const std::string path = "imu.";
    plan.imu.present = true;
    check_role(imu, path, source, "imu", "imu");
    if (imu["name"].IsDefined()) plan.imu.name = get_string(imu, "name", path, source);
    const std::string bus = get_string(imu, "bus", path, source);
    plan.imu.bus = plan.bus_index(bus);
    if (plan.imu.bus < 0) fail(source, path + "bus", bus, "the name of a bus listed under 'buses'");
    plan.imu.node = static_cast<std::uint8_t>(get_int(imu, "node", path, source, 1, 127, nullptr));
    if (!nodes.insert({plan.imu.bus, plan.imu.node}).second) {
      fail(source, path + "node", std::to_string(plan.imu.node), "a node id not used by another node on bus " + bus);
    }
    plan.imu.rate_divider = divider(imu, path, source);
    fixed.imu = sync_phase(imu, path, source, plan.imu.rate_divider);
    plan.imu.eds = imu["eds"].IsDefined() ? eds_files.get(imu, "eds", path, source) : imu_eds;
    plan.imu.sdo_timeout_ms = get_int(imu, "sdo_timeout_ms", path, source, 1, 10000, &plan.sdo_timeout_ms);
    plan.imu.sdo_retries = get_int(imu, "sdo_retries", path, source, 0, 10, &plan.sdo_retries);
  }
  if (const YAML::Node others = root["nodes"]; others.IsDefined() && !others.IsNull()) {
    if (!others.IsSequence()) fail(source, "nodes", text(others), "a list of nodes {name, role: other, bus, node, eds, tpdos, rpdo}");
    for (std::size_t i = 0; i < others.size(); ++i) {
      const YAML::Node o = others[i];
      const std::string path = "nodes[" + std::to_string(i) + "].";
      OtherNodeConfig c;
      c.name = get_string(o, "name", path, source);
      if (!joint_names.insert(c.name).second || (plan.imu.present && c.name == plan.imu.name)) {
        fail(source, path + "name", c.name, "a name not used by a joint, the IMU or another node");
      }
      const std::string role = get_string(o, "role", path, source);
      if (role != "other") {
        fail(source, path + "role", role, role == "drive" || role == "imu"
                                              ? "'other' (drives are listed under 'joints', the IMU under 'imu')"
                                              : "'other' (the roles are drive: under 'joints', imu: under 'imu', other: here)");
      }
      const std::string bus = get_string(o, "bus", path, source);
      c.bus = plan.bus_index(bus);
      if (c.bus < 0) fail(source, path + "bus", bus, "the name of a bus listed under 'buses'");
      c.node = static_cast<std::uint8_t>(get_int(o, "node", path, source, 1, 127, nullptr));
      if (c.node == protocol::kMasterNodeId) fail(source, path + "node", "127", "a node id 1..126 (127 is the master's heartbeat)");
      if (!nodes.insert({c.bus, c.node}).second) {
        fail(source, path + "node", std::to_string(c.node), "a node id not used by another node on bus " + bus);
      }
      c.rate_divider = divider(o, path, source);
      fixed.nodes.push_back(sync_phase(o, path, source, c.rate_divider));
      if (!o["eds"].IsDefined()) fail(source, path + "eds", "", "the node's EDS or DCF file (a node of role other has no built-in description)");
      c.eds = eds_files.get(o, "eds", path, source);
      c.sdo_timeout_ms = get_int(o, "sdo_timeout_ms", path, source, 1, 10000, &plan.sdo_timeout_ms);
      c.sdo_retries = get_int(o, "sdo_retries", path, source, 0, 10, &plan.sdo_retries);
      const YAML::Node tp = o["tpdos"];
      const bool fd = plan.buses[static_cast<std::size_t>(c.bus)].fd();
      if (tp.IsDefined() && !tp.IsNull()) {
        if (!tp.IsSequence() || tp.size() > 3) fail(source, path + "tpdos", text(tp), "a list of at most 3 TPDOs, each a list of objects \"0xIIII:SS\"");
        for (std::size_t t = 0; t < tp.size(); ++t) {
          const std::string tpath = path + "tpdos[" + std::to_string(t) + "]";
          if (!tp[t].IsSequence() || tp[t].size() == 0 || tp[t].size() > canopen::kMaxPdoEntries) {
            fail(source, tpath, text(tp[t]), "a list of 1.." + std::to_string(canopen::kMaxPdoEntries) + " objects \"0xIIII:SS\"");
          }
          canopen::PdoMapping m;
          parse_pdo_objects(tp[t], tpath, source, *c.eds, fd, "TPDO", "0x6401:01", m,
                            [&](const eds::Entry& entry, const std::string& obj, const std::string&, std::uint16_t, std::uint8_t,
                                unsigned) { c.values.push_back({entry.name, obj, entry.data_type}); });
          c.tpdos.push_back(m);
        }
      }
      if (const YAML::Node rp = o["rpdo"]; rp.IsDefined() && !rp.IsNull()) {
        const std::string rpath = path + "rpdo";
        if (!rp.IsSequence() || rp.size() == 0 || rp.size() > kMaxOtherNodeOutputs) {
          fail(source, rpath, text(rp), "a list of 1.." + std::to_string(kMaxOtherNodeOutputs) +
                                            " output objects \"0xIIII:SS\" (the node's RPDO1)");
        }
        parse_pdo_objects(rp, rpath, source, *c.eds, fd, "RPDO", "0x6200:01", c.rpdo,
                          [&](const eds::Entry& entry, const std::string& obj, const std::string& epath, std::uint16_t index,
                              std::uint8_t sub, unsigned b) {
          for (const OtherNodeConfig::Output& prev : c.outputs) {
            if (prev.index == index && prev.sub == sub) fail(source, epath, obj, "an object not mapped twice in the rpdo");
          }
          OtherNodeConfig::Output out;
          out.name = entry.name;
          out.object = obj;
          out.index = index;
          out.sub = sub;
          out.data_type = entry.data_type;
          type_range(entry.data_type, b, out.min, out.max);
          if (const auto lo = eds_number(entry.low_limit, entry.data_type, b)) out.min = std::max(out.min, *lo);
          if (const auto hi = eds_number(entry.high_limit, entry.data_type, b)) out.max = std::min(out.max, *hi);
          if (out.min > out.max) {
            fail(source, epath, obj, "an object with LowLimit <= HighLimit (" + c.eds->where(entry) + ")");
          }
          const std::string& dv = entry.parameter_value.empty() ? entry.default_value : entry.parameter_value;
          if (const auto d0 = eds_number(dv, entry.data_type, b)) out.initial = std::clamp(*d0, out.min, out.max);
          else out.initial = std::clamp(0.0, out.min, out.max);
          c.outputs.push_back(out);
        });
      }
      if (const YAML::Node rr = o["rpdo_refresh_ms"]; rr.IsDefined() && !rr.IsNull()) {
        const std::string key = path + "rpdo_refresh_ms";
        if (c.outputs.empty()) fail(source, key, text(rr), "no rpdo_refresh_ms on a node without rpdo (it paces the node's outputs)");
        c.rpdo_refresh_ms = get_int(o, "rpdo_refresh_ms", path, source, 1, 60000, nullptr);
        const double period_ms = 1000.0 * c.rate_divider / plan.cycle_rate_hz;
        char b[256];
        if (c.rpdo_refresh_ms < period_ms) {
          std::snprintf(b, sizeof(b), "at least the node's RPDO period (%g ms at %g Hz, rate_divider %d)", period_ms,
                        plan.cycle_rate_hz, c.rate_divider);
          fail(source, key, text(rr), b);
        }
        // The node's deadline monitoring (0x1400:05 = rpdo_timeout_ms, written where its EDS has it
        // writable) must not expire between two refreshes: a refresh goes out up to one period late.
        const eds::Entry* timer = c.eds->find(protocol::kRpdoComm, protocol::kCommEventTimer);
        if (timer != nullptr && timer->writable() && plan.rpdo_timeout_ms <= c.rpdo_refresh_ms + 2.0 * period_ms) {
          std::snprintf(b, sizeof(b),
                        "less than rpdo_timeout_ms = %d minus two of the node's RPDO periods (%g ms), or the node's RPDO "
                        "deadline 0x1400:05 expires between refreshes",
                        plan.rpdo_timeout_ms, 2.0 * period_ms);
          fail(source, key, text(rr), b);
        }
      }
      if (c.values.size() > kMaxOtherNodeValues) {
        fail(source, path + "tpdos", text(tp), "at most " + std::to_string(kMaxOtherNodeValues) + " mapped objects per node");
      }
      plan.nodes.push_back(c);
    }
  }
  if (root["offsets_file"].IsDefined()) {
    const std::string rel = get_string(root, "offsets_file", "", source);
    const std::filesystem::path dir = std::filesystem::path(source).parent_path();
    plan.offsets_file = std::filesystem::path(rel).is_absolute() ? std::filesystem::path(rel) : dir / rel;
    std::map<std::string, double> offsets;
    try {
      offsets = load_offsets(plan.offsets_file, plan);
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(source + ": key 'offsets_file' = '" + rel + "': " + e.what());
    }
    for (JointConfig& j : plan.joints) {
      if (const auto it = offsets.find(j.name); it != offsets.end()) j.scaling.offset_rad = it->second;
    }
  }
  for (std::size_t i = 0; i < plan.joints.size(); ++i) {
    const JointConfig& c = plan.joints[i];
    check_description(plan, "joints[" + std::to_string(i) + "] " + c.name, c.bus, c.node, *c.eds, NodeRole::kDrive, c.rate_divider, c.mode,
                      c.torque_feedforward);
  }
  if (plan.imu.present) {
    check_description(plan, "imu " + plan.imu.name, plan.imu.bus, plan.imu.node, *plan.imu.eds, NodeRole::kImu, plan.imu.rate_divider);
  }
  for (std::size_t i = 0; i < plan.nodes.size(); ++i) {
    const OtherNodeConfig& c = plan.nodes[i];
    check_description(plan, "nodes[" + std::to_string(i) + "] " + c.name, c.bus, c.node, *c.eds, NodeRole::kOther, c.rate_divider,
                      other_node_pdos(c), 0);
  }
  assign_phases(plan, fixed);
  return plan;
}

BusPlan load_bus_plan(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file.string() + ": cannot open the bus plan file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_bus_plan(ss.str(), file.string());
}

namespace {

constexpr int kSlots = protocol::kSyncCounterOverflow;

double frame_time(const BusConfig& b, bool pdo, std::uint8_t len) {
  const bool fd = pdo && b.fd();  // SYNC, SDO, NMT, heartbeat, EMCY stay classic frames
  return worst_case_frame_time_s(fd, fd, false, fd ? fd_round_up_length(len) : len, b.bitrate,
                                 fd ? b.data_bitrate : b.bitrate);
}

// Bus time (s) of one node in a cycle where it is active.
double node_cycle_time(const BusConfig& b, const protocol::PdoSet& s) {
  double t = 0;
  for (std::uint8_t i = 0; i < s.tpdo_count; ++i) t += frame_time(b, true, s.tpdo[i].byte_size());
  if (s.rpdo_count > 0) t += frame_time(b, true, s.rpdo.byte_size());
  return t;
}

struct BusBudget {
  std::vector<double> slot_s = std::vector<double>(kSlots, 0.0);
  double sporadic_s = 0;  // one maximal classic frame (EMCY, SDO or heartbeat) per period
  double average_s = 0;   // per period
  int nodes = 0;
};

std::vector<BusBudget> budgets(const BusPlan& plan) {
  std::vector<BusBudget> out(plan.buses.size());
  const double period = 1.0 / plan.cycle_rate_hz;
  for (std::size_t i = 0; i < plan.buses.size(); ++i) {
    const double sync = frame_time(plan.buses[i], false, 1);
    for (double& s : out[i].slot_s) s = sync;
    out[i].average_s = sync;
    out[i].sporadic_s = frame_time(plan.buses[i], false, 8);
  }
  auto add = [&](int bus, int div, int phase, const protocol::PdoSet& s) {
    const BusConfig& b = plan.buses[static_cast<std::size_t>(bus)];
    BusBudget& bb = out[static_cast<std::size_t>(bus)];
    const double t = node_cycle_time(b, s);
    for (int k = phase; k < kSlots; k += div) bb.slot_s[static_cast<std::size_t>(k)] += t;
    bb.average_s += t / div;
    const double hb = frame_time(b, false, 1);
    bb.average_s += hb * period * 1000.0 / plan.heartbeat_producer_ms;
    ++bb.nodes;
  };
  for (const JointConfig& j : plan.joints) {
    add(j.bus, j.rate_divider, j.phase, protocol::drive_pdos(plan.buses[static_cast<std::size_t>(j.bus)].fd(), j.mode, j.torque_feedforward));
  }
  if (plan.imu.present) add(plan.imu.bus, plan.imu.rate_divider, plan.imu.phase, protocol::imu_pdos(plan.buses[static_cast<std::size_t>(plan.imu.bus)].fd()));
  for (const OtherNodeConfig& c : plan.nodes) add(c.bus, c.rate_divider, c.phase, other_node_pdos(c));
  if (plan.master_heartbeat_ms > 0) {
    for (std::size_t i = 0; i < plan.buses.size(); ++i) {
      out[i].average_s += frame_time(plan.buses[i], false, 1) * period * 1000.0 / plan.master_heartbeat_ms;
    }
  }
  return out;
}

}  // namespace

namespace {
void assign_phases(BusPlan& plan, const FixedPhases& fixed) {
  std::vector<std::vector<double>> slots(plan.buses.size(), std::vector<double>(kSlots, 0.0));
  auto occupy = [&](int bus, int div, int phase, const protocol::PdoSet& s) {
    auto& sl = slots[static_cast<std::size_t>(bus)];
    const double t = node_cycle_time(plan.buses[static_cast<std::size_t>(bus)], s);
    for (int k = phase; k < kSlots; k += div) sl[static_cast<std::size_t>(k)] += t;
    return phase;
  };
  auto fixed_at = [](const std::vector<int>& v, std::size_t i) { return i < v.size() ? v[i] : -1; };
  // The plan's own sync_phase values first: the HAL places the others around them.
  for (std::size_t i = 0; i < plan.joints.size(); ++i) {
    JointConfig& j = plan.joints[i];
    if (const int p = fixed_at(fixed.joints, i); p >= 0) {
      j.phase = occupy(j.bus, j.rate_divider, p, protocol::drive_pdos(plan.buses[static_cast<std::size_t>(j.bus)].fd(), j.mode, j.torque_feedforward));
    }
  }
  if (plan.imu.present && fixed.imu >= 0) {
    plan.imu.phase = occupy(plan.imu.bus, plan.imu.rate_divider, fixed.imu, protocol::imu_pdos(plan.buses[static_cast<std::size_t>(plan.imu.bus)].fd()));
  }
  for (std::size_t i = 0; i < plan.nodes.size(); ++i) {
    OtherNodeConfig& c = plan.nodes[i];
    if (const int p = fixed_at(fixed.nodes, i); p >= 0) c.phase = occupy(c.bus, c.rate_divider, p, other_node_pdos(c));
  }
  auto place = [&](int bus, int div, const protocol::PdoSet& s) {
    auto& sl = slots[static_cast<std::size_t>(bus)];
    const double t = node_cycle_time(plan.buses[static_cast<std::size_t>(bus)], s);
    int best = 0;
    double best_peak = 1e300;
    for (int p = 0; p < div; ++p) {
      double peak = 0;
      for (int k = p; k < kSlots; k += div) peak = std::max(peak, sl[static_cast<std::size_t>(k)]);
      if (peak < best_peak - 1e-15) {
        best_peak = peak;
        best = p;
      }
    }
    for (int k = best; k < kSlots; k += div) sl[static_cast<std::size_t>(k)] += t;
    return best;
  };
  // Full-rate nodes first (they occupy every slot), then divided nodes by decreasing rate.
  for (int div = 1; div <= kSlots; ++div) {
    for (std::size_t i = 0; i < plan.joints.size(); ++i) {
      JointConfig& j = plan.joints[i];
      if (j.rate_divider == div && fixed_at(fixed.joints, i) < 0) {
        j.phase = place(j.bus, div, protocol::drive_pdos(plan.buses[static_cast<std::size_t>(j.bus)].fd(), j.mode, j.torque_feedforward));
      }
    }
    if (plan.imu.present && plan.imu.rate_divider == div && fixed.imu < 0) {
      plan.imu.phase = place(plan.imu.bus, div, protocol::imu_pdos(plan.buses[static_cast<std::size_t>(plan.imu.bus)].fd()));
    }
    for (std::size_t i = 0; i < plan.nodes.size(); ++i) {
      OtherNodeConfig& c = plan.nodes[i];
      if (c.rate_divider == div && fixed_at(fixed.nodes, i) < 0) c.phase = place(c.bus, div, other_node_pdos(c));
    }
  }
}

}  // namespace

void plan_phases(BusPlan& plan) { assign_phases(plan, FixedPhases{}); }

std::vector<BusLoad> compute_bus_loads(const BusPlan& plan) {
  const std::vector<BusBudget> b = budgets(plan);
  const double period = 1.0 / plan.cycle_rate_hz;
  std::vector<BusLoad> out;
  for (std::size_t i = 0; i < b.size(); ++i) {
    BusLoad l;
    l.bus = plan.buses[i].name;
    const auto it = std::max_element(b[i].slot_s.begin(), b[i].slot_s.end());
    l.worst_cycle = static_cast<int>(it - b[i].slot_s.begin());
    l.peak = (*it + b[i].sporadic_s) / period;
    l.average = b[i].average_s / period;
    l.nodes = b[i].nodes;
    out.push_back(l);
  }
  return out;
}

std::string format_bus_loads(const std::vector<BusLoad>& loads, const BusPlan& plan) {
  std::string s;
  char line[256];
  for (std::size_t i = 0; i < loads.size(); ++i) {
    const BusConfig& b = plan.buses[i];
    std::snprintf(line, sizeof(line),
                  "bus %s (%s, %s %.0f/%.0f kbit/s, %d nodes, %.0f Hz SYNC): worst-case %.1f %% "
                  "(SYNC slot %d), average %.1f %%\n",
                  b.name.c_str(), b.interface.c_str(), b.fd() ? "CAN FD" : "classic", b.bitrate / 1e3,
                  (b.fd() ? b.data_bitrate : b.bitrate) / 1e3, loads[i].nodes, plan.cycle_rate_hz,
                  100.0 * loads[i].peak, loads[i].worst_cycle, 100.0 * loads[i].average);
    s += line;
  }
  return s;
}

std::vector<std::string> check_bus_loads(const std::vector<BusLoad>& loads, const BusPlan& plan) {
  std::vector<std::string> warnings;
  char line[256];
  for (const BusLoad& l : loads) {
    if (l.peak > kBusLoadLimit) {
      std::snprintf(line, sizeof(line),
                    "%s: bus '%s' worst-case load %.1f %% exceeds 100 %% at %.0f Hz: move nodes to "
                    "another bus, raise rate_divider of slow joints, or use CAN FD (data_bitrate)",
                    plan.source.c_str(), l.bus.c_str(), 100.0 * l.peak, plan.cycle_rate_hz);
      throw std::runtime_error(line);
    }
    if (l.peak > kBusLoadWarn) {
      std::snprintf(line, sizeof(line), "bus '%s' worst-case load %.1f %% is above 70 %%", l.bus.c_str(),
                    100.0 * l.peak);
      warnings.emplace_back(line);
    }
  }
  return warnings;
}

}  // namespace comand::hal
