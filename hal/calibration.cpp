#include "hal/calibration.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>
#include <stdexcept>

namespace comand::hal {

namespace {

bool is_joint(const BusPlan& plan, const std::string& name) {
  for (const JointConfig& j : plan.joints) {
    if (j.name == name) return true;
  }
  return false;
}

// {key: {joint: number}} of a YAML file, names checked against the plan.
std::map<std::string, double> read_joint_map(const std::filesystem::path& file, const char* key, const BusPlan& plan) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(file.string());
  } catch (const YAML::BadFile&) {
    throw std::runtime_error(file.string() + ": cannot open the file");
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(file.string() + ": " + e.what());
  }
  const YAML::Node m = root.IsMap() ? root[key] : YAML::Node();
  if (!m.IsMap()) throw std::runtime_error(file.string() + ": key '" + key + "': expected a mapping {joint name: angle in rad}");
  std::map<std::string, double> out;
  for (const auto& kv : m) {
    const std::string name = kv.first.as<std::string>();
    if (!is_joint(plan, name)) {
      throw std::runtime_error(file.string() + ": key '" + key + "." + name + "': not a joint of the bus plan " + plan.source);
    }
    double v = 0;
    try {
      v = kv.second.as<double>();
    } catch (const YAML::Exception&) {
      throw std::runtime_error(file.string() + ": key '" + key + "." + name + "' = '" + kv.second.as<std::string>("?") +
                               "': expected a number (rad)");
    }
    if (!std::isfinite(v) || std::abs(v) > 10.0) {
      throw std::runtime_error(file.string() + ": key '" + key + "." + name + "' = '" + kv.second.as<std::string>("?") +
                               "': expected a finite angle in [-10, 10] rad");
    }
    out[name] = v;
  }
  return out;
}

}  // namespace

std::map<std::string, double> load_pose(const std::filesystem::path& pose_file, const BusPlan& plan) {
  std::map<std::string, double> pose;
  if (pose_file.empty()) {
    for (const JointConfig& j : plan.joints) pose[j.name] = 0.0;
    return pose;
  }
  pose = read_joint_map(pose_file, "joints", plan);
  std::string missing;
  for (const JointConfig& j : plan.joints) {
    if (pose.count(j.name) == 0) missing += (missing.empty() ? "" : ", ") + j.name;
  }
  if (!missing.empty()) throw std::runtime_error(pose_file.string() + ": key 'joints': the pose must give every joint; missing: " + missing);
  return pose;
}

std::vector<JointOffset> compute_offsets(const BusPlan& plan, std::span<const std::int32_t> counts,
                                         const std::map<std::string, double>& pose) {
  if (counts.size() != plan.joints.size()) {
    throw std::runtime_error(plan.source + ": calibration: " + std::to_string(counts.size()) + " positions for " +
                             std::to_string(plan.joints.size()) + " joints");
  }
  std::vector<JointOffset> out;
  for (std::size_t i = 0; i < plan.joints.size(); ++i) {
    const JointConfig& j = plan.joints[i];
    const auto it = pose.find(j.name);
    if (it == pose.end()) throw std::runtime_error(plan.source + ": calibration: the pose has no angle for joint " + j.name);
    cia402::JointScaling zero = j.scaling;
    zero.offset_rad = 0.0;
    JointOffset o;
    o.joint = j.name;
    o.counts = counts[i];
    o.pose_rad = it->second;
    o.offset_rad = it->second - zero.position_rad(counts[i]);
    o.previous_rad = j.scaling.offset_rad;
    out.push_back(o);
  }
  return out;
}

std::string format_offsets(const std::vector<JointOffset>& offsets, const std::string& comment) {
  std::ostringstream o;
  o << "# Joint offsets (offset_rad = joint angle at encoder count 0), written by comanctl calibrate.\n";
  std::istringstream c(comment);
  for (std::string line; std::getline(c, line);) o << "# " << line << "\n";
  o << "offsets:\n";
  for (const JointOffset& j : offsets) {
    char b[160];
    std::snprintf(b, sizeof(b), "  %s: %.9f  # %d counts at %.6f rad (was %.9f)\n", j.joint.c_str(), j.offset_rad, j.counts,
                  j.pose_rad, j.previous_rad);
    o << b;
  }
  return o.str();
}

std::map<std::string, double> load_offsets(const std::filesystem::path& file, const BusPlan& plan) {
  return read_joint_map(file, "offsets", plan);
}

}  // namespace comand::hal
