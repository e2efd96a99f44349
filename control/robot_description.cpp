#include "control/robot_description.hpp"

#include "control/dynamics.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>

namespace comand::control {

namespace {

// Error context: file and the key path being read.
class Reader {
 public:
  explicit Reader(std::filesystem::path source) : source_(std::move(source)) {}

  [[noreturn]] void fail(const YAML::Node* node, const std::string& key, const std::string& value,
                         const std::string& expected) const {
    std::ostringstream s;
    s << source_.string();
    if (node != nullptr && node->Mark().line >= 0) s << ":" << node->Mark().line + 1;
    s << ": key '" << (key.empty() ? std::string("(top level)") : key) << "'";
    if (!value.empty()) s << ": value '" << value << "'";
    s << ": expected " << expected;
    throw std::runtime_error(s.str());
  }

  static std::string show(const YAML::Node& node) {
    if (!node.IsDefined() || node.IsNull()) return "";
    if (node.IsScalar()) return node.Scalar();
    YAML::Emitter e;
    e << YAML::Flow << node;
    return e.c_str();
  }

  // Map with exactly the allowed keys (all required unless listed in optional).
  void check_keys(const YAML::Node& map, const std::string& key, const std::vector<std::string>& required,
                  const std::vector<std::string>& optional = {}) const {
    std::vector<std::string> all = required;
    all.insert(all.end(), optional.begin(), optional.end());
    if (!map.IsMap()) fail(&map, key, show(map), "a mapping with keys " + join(all));
    for (const auto& kv : map) {
      const std::string k = kv.first.Scalar();
      bool known = false;
      for (const std::string& r : all) known = known || r == k;
      if (!known) fail(&kv.first, prefix(key) + k, "", "one of the keys " + join(all) + " (unknown key)");
    }
    for (const std::string& r : required)
      if (!map[r]) fail(&map, prefix(key) + r, "", "this key to be present (it is missing)");
  }

  std::string string(const YAML::Node& node, const std::string& key) const {
    if (!node.IsScalar() || node.Scalar().empty()) fail(&node, key, show(node), "a non-empty string");
    return node.Scalar();
  }

  double number(const YAML::Node& node, const std::string& key, const std::string& unit) const {
    double x = 0.0;
    if (!node.IsScalar() || !YAML::convert<double>::decode(node, x) || !std::isfinite(x))
      fail(&node, key, show(node), "a finite number (" + unit + ")");
    return x;
  }

  std::vector<std::string> strings(const YAML::Node& node, const std::string& key) const {
    if (!node.IsSequence()) fail(&node, key, show(node), "a list of names");
    std::vector<std::string> out;
    for (std::size_t i = 0; i < node.size(); ++i) out.push_back(string(node[i], key + "[" + std::to_string(i) + "]"));
    return out;
  }

  [[nodiscard]] const std::filesystem::path& source() const noexcept { return source_; }

  static std::string prefix(const std::string& key) { return key.empty() ? key : key + "."; }
  static std::string join(const std::vector<std::string>& names) {
    std::string s;
    for (const std::string& n : names) s += (s.empty() ? "" : ", ") + n;
    return s;
  }

 private:
  std::filesystem::path source_;
};

}  // namespace

RobotDescription parse_robot_description(const std::string& yaml_text, const std::filesystem::path& source) {
  const Reader r(source);
  YAML::Node loaded;
  try {
    loaded = YAML::Load(yaml_text);
  } catch (const YAML::ParserException& e) {
    throw std::runtime_error(source.string() + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
  }
  const YAML::Node& root = loaded;
  r.check_keys(root, "", {"name", "urdf", "base_link", "imu", "legs", "feet", "sole", "nominal_posture"},
               {"upper_body", "meshes", "collision_boxes", "controller"});
  // Simulator-only keys (sim/robot_description.cpp checks their content).
  if (root["meshes"]) r.check_keys(root["meshes"], "meshes", {}, {"paths", "missing"});
  if (const YAML::Node boxes = root["collision_boxes"]; boxes && !boxes.IsMap())
    r.fail(&boxes, "collision_boxes", Reader::show(boxes), "a mapping link -> {size, xyz, rpy}");
  RobotDescription d;
  d.source = source;
  d.name = r.string(root["name"], "name");
  const std::filesystem::path urdf = r.string(root["urdf"], "urdf");
  d.urdf = urdf.is_absolute() ? urdf : source.parent_path() / urdf;
  d.base_link = r.string(root["base_link"], "base_link");
  if (root["controller"]) {
    const std::filesystem::path params = r.string(root["controller"], "controller");
    d.controller_params = params.is_absolute() ? params : source.parent_path() / params;
  }
  r.check_keys(root["imu"], "imu", {"frame"});
  d.imu_frame = r.string(root["imu"]["frame"], "imu.frame");

  r.check_keys(root["legs"], "legs", {"left", "right"});
  const char* sides[2] = {"left", "right"};
  for (int s = 0; s < 2; ++s) {
    const std::string key = std::string("legs.") + sides[s];
    const YAML::Node leg = root["legs"][sides[s]];
    const std::vector<std::string> names = r.strings(leg, key);
    if (names.size() < static_cast<std::size_t>(kMinLegJoints) || names.size() > static_cast<std::size_t>(kMaxLegJoints))
      r.fail(&leg, key, Reader::show(leg),
             std::to_string(kMinLegJoints) + " to " + std::to_string(kMaxLegJoints) +
                 " joints forming a chain from the base link to the foot, in chain order, got " + std::to_string(names.size()));
    d.legs[static_cast<std::size_t>(s)] = names;
  }
  d.upper_body_listed = static_cast<bool>(root["upper_body"]);
  if (d.upper_body_listed) d.upper_body = r.strings(root["upper_body"], "upper_body");

  r.check_keys(root["feet"], "feet", {"left", "right"});
  for (int s = 0; s < 2; ++s) {
    const std::string key = std::string("feet.") + sides[s];
    const YAML::Node foot = root["feet"][sides[s]];
    r.check_keys(foot, key, {"link", "sole_frame"}, {"sole_offset"});
    FootDescription& f = d.feet[static_cast<std::size_t>(s)];
    f.link = r.string(foot["link"], key + ".link");
    f.sole_frame = r.string(foot["sole_frame"], key + ".sole_frame");
    if (const YAML::Node offset = foot["sole_offset"]; offset) {
      r.check_keys(offset, key + ".sole_offset", {}, {"xyz", "rpy"});
      Se3 m = Se3::identity();
      const auto triple = [&](const char* k) {
        Vector3 v = Vector3::Zero();
        const YAML::Node n = offset[k];
        if (!n) return v;
        const std::string kk = key + ".sole_offset." + k;
        if (!n.IsSequence() || n.size() != 3) r.fail(&n, kk, Reader::show(n), "a list of 3 numbers");
        for (std::size_t i = 0; i < 3; ++i) v(static_cast<Eigen::Index>(i)) = r.number(n[i], kk + "[" + std::to_string(i) + "]", "m or rad");
        return v;
      };
      m.translation = triple("xyz");
      const Vector3 rpy = triple("rpy");
      m.rotation = (Eigen::AngleAxisd(rpy.z(), Vector3::UnitZ()) * Eigen::AngleAxisd(rpy.y(), Vector3::UnitY()) *
                    Eigen::AngleAxisd(rpy.x(), Vector3::UnitX()))
                       .toRotationMatrix();
      f.sole_offset = m;
    }
  }

  const YAML::Node sole = root["sole"];
  const auto rectangle = [&](const YAML::Node& node, const std::string& key) {
    r.check_keys(node, key, {"x_min", "x_max", "y_min", "y_max"});
    SoleRectangle rect;
    rect.x_min_m = r.number(node["x_min"], key + ".x_min", "m");
    rect.x_max_m = r.number(node["x_max"], key + ".x_max", "m");
    rect.y_min_m = r.number(node["y_min"], key + ".y_min", "m");
    rect.y_max_m = r.number(node["y_max"], key + ".y_max", "m");
    if (!(rect.x_min_m < rect.x_max_m))
      r.fail(&node, key + ".x_min", Reader::show(node["x_min"]), "x_min < x_max (" + Reader::show(node["x_max"]) + ")");
    if (!(rect.y_min_m < rect.y_max_m))
      r.fail(&node, key + ".y_min", Reader::show(node["y_min"]), "y_min < y_max (" + Reader::show(node["y_max"]) + ")");
    return rect;
  };
  if (sole.IsMap() && (sole["left"] || sole["right"])) {
    r.check_keys(sole, "sole", {"left", "right"});
    d.soles = {rectangle(sole["left"], "sole.left"), rectangle(sole["right"], "sole.right")};
    d.sole = {std::max(d.soles[0].x_min_m, d.soles[1].x_min_m), std::min(d.soles[0].x_max_m, d.soles[1].x_max_m),
              std::max(d.soles[0].y_min_m, d.soles[1].y_min_m), std::min(d.soles[0].y_max_m, d.soles[1].y_max_m)};
    if (!(d.sole.x_min_m < d.sole.x_max_m) || !(d.sole.y_min_m < d.sole.y_max_m))
      r.fail(&sole, "sole", Reader::show(sole), "left and right rectangles that overlap in their sole frames");
  } else {
    d.sole = rectangle(sole, "sole");
    d.soles = {d.sole, d.sole};
  }

  const YAML::Node posture = root["nominal_posture"];
  if (!posture.IsMap()) r.fail(&posture, "nominal_posture", Reader::show(posture), "a mapping joint name -> angle (rad)");
  for (const auto& kv : posture) {
    const std::string joint = kv.first.Scalar();
    for (const auto& [seen, value] : d.nominal_posture)
      if (seen == joint) r.fail(&kv.first, "nominal_posture." + joint, "", "each joint at most once");
    d.nominal_posture.emplace_back(joint, r.number(kv.second, "nominal_posture." + joint, "rad"));
  }
  return d;
}

RobotDescription load_robot_description(const std::filesystem::path& yaml_path) {
  std::ifstream in(yaml_path, std::ios::binary);
  if (!in) throw std::runtime_error(yaml_path.string() + ": cannot open robot description");
  std::ostringstream text;
  text << in.rdbuf();
  return parse_robot_description(text.str(), yaml_path);
}

namespace {

[[noreturn]] void fail(const RobotDescription& d, const std::string& key, const std::string& value,
                       const std::string& expected) {
  throw std::runtime_error(d.source.string() + ": key '" + key + "': value '" + value + "': expected " + expected);
}

// What a user can do about a mimic joint (URDF <mimic>) that a leg's chain cannot take.
std::string leg_mimic_advice() {
  return ". A mimic joint in a leg (a split knee, a linkage ankle) is listed in that leg's chain like any leg joint and must follow "
         "a joint of the same leg; a joint outside the legs cannot follow a leg joint (docs/new-robot.md, 'Mimic joints')";
}

}  // namespace

RobotIndices resolve_robot(const RobotDescription& d, const Model& model) {
  RobotIndices idx;
  const std::string urdf = "(URDF " + model.source() + ")";
  const auto joint = [&](const std::string& name, const std::string& key) {
    const auto j = model.find_joint(name);
    if (!j) fail(d, key, name, "a movable joint of the URDF " + urdf);
    return *j;
  };
  const auto frame = [&](const std::string& name, const std::string& key) {
    const auto f = model.find_frame(name);
    if (!f) {
      const bool sole = key.ends_with(".sole_frame");
      fail(d, key, name,
           "a link of the URDF " + urdf +
               (sole ? "; a URDF without sole links: give the sole as an offset from the foot link, " +
                           key.substr(0, key.size() - 10) + "sole_offset: {xyz: [x, y, z], rpy: [r, p, y]}"
                     : std::string()));
    }
    return *f;
  };

  if (model.body_link(0) != d.base_link || !model.find_frame(d.base_link))
    fail(d, "base_link", d.base_link, "the model's floating-base link '" + model.body_link(0) + "' (load the model with this base_link)");
  idx.imu_frame = frame(d.imu_frame, "imu.frame");

  // A mimic joint on the tree path from body `from` down to body `to` (`from` an ancestor), or -1:
  // one left out of a leg's list shows up as a gap in its chain.
  const auto mimic_between = [&](int from, int to) {
    int b = to;
    while (b > from) b = model.parent(b);
    for (int c = to; b == from && c > from; c = model.parent(c))
      if (model.joint(c - 1).is_mimic()) return c - 1;
    return -1;
  };

  std::set<int> used;
  const char* sides[2] = {"left", "right"};
  for (int s = 0; s < 2; ++s) {
    const auto side = static_cast<std::size_t>(s);
    int parent_body = 0;
    const auto n_leg = d.legs[side].size();
    for (std::size_t k = 0; k < n_leg; ++k) {
      const std::string key = std::string("legs.") + sides[s] + "[" + std::to_string(k) + "]";
      const std::string& name = d.legs[side][k];
      const int j = joint(name, key);
      if (!used.insert(j).second) fail(d, key, name, "each joint listed once in legs and upper_body");
      if (const int m = mimic_between(parent_body, model.parent(j + 1)); m >= 0)
        fail(d, key, name, "the child of '" + (k == 0 ? d.base_link : d.legs[side][k - 1]) + "' in the chain, but mimic joint '" +
                               model.joint(m).name + "' (it mimics '" + model.joint(model.joint(m).mimic_leader).name +
                               "') lies between them: list it in the leg's chain" + leg_mimic_advice());
      if (model.parent(j + 1) != parent_body)
        fail(d, key, name,
             k == 0 ? "the first leg joint to hang from the base link '" + d.base_link + "' (it hangs from '" + model.joint(j).parent_link + "')"
                    : "the child of '" + d.legs[side][k - 1] + "' in the chain (it hangs from '" +
                          model.joint(j).parent_link + "'); list a leg's joints in chain order from the base");
      idx.leg_joints[side].push_back(j);
      parent_body = j + 1;
    }
    const std::string key = std::string("feet.") + sides[s];
    const FootDescription& foot = d.feet[side];
    idx.foot_frames[side] = frame(foot.link, key + ".link");
    if (const int m = mimic_between(parent_body, model.frame(idx.foot_frames[side]).body); m >= 0)
      fail(d, key + ".link", foot.link, "a link rigidly attached after the last leg joint '" + d.legs[side].back() +
                                            "', but mimic joint '" + model.joint(m).name + "' (it mimics '" +
                                            model.joint(model.joint(m).mimic_leader).name +
                                            "') lies between them: list it as the leg's last joint" + leg_mimic_advice());
    if (model.frame(idx.foot_frames[side]).body != parent_body)
      fail(d, key + ".link", foot.link, "a link rigidly attached after the last leg joint '" + d.legs[side].back() + "'");
    idx.sole_frames[side] = frame(foot.sole_frame, key + ".sole_frame");
    if (model.frame(idx.sole_frames[side]).body != parent_body)
      fail(d, key + ".sole_frame", foot.sole_frame, "a frame rigidly attached to the foot link '" + foot.link + "'");
  }
  // Checked after the chains, which name a mimic joint left out of a leg first: a leg's mimic
  // joint follows a joint of its own leg, and only a joint of that leg follows a leg joint.
  for (int s = 0; s < 2; ++s) {
    const auto& leg = idx.leg_joints[static_cast<std::size_t>(s)];
    for (std::size_t k = 0; k < leg.size(); ++k) {
      const std::string key = std::string("legs.") + sides[s] + "[" + std::to_string(k) + "]";
      const JointInfo& info = model.joint(leg[k]);
      if (info.is_mimic() && std::find(leg.begin(), leg.end(), info.mimic_leader) == leg.end())
        fail(d, key, info.name, "a mimic joint that follows a joint of the " + std::string(sides[s]) + " leg: '" + info.name +
                                    "' mimics '" + model.joint(info.mimic_leader).name + "'" + leg_mimic_advice());
      for (const int m : model.mimic_joints())
        if (model.joint(m).mimic_leader == leg[k] && std::find(leg.begin(), leg.end(), m) == leg.end())
          fail(d, key, info.name,
               "a leg joint that only joints of its own leg mimic: '" + model.joint(m).name + "' (on link '" + model.joint(m).child_link +
                   "') mimics it" + leg_mimic_advice());
    }
  }
  // The IMU on the base link or the upper body (behind waist joints), never on a leg.
  for (int b = model.frame(idx.imu_frame).body; b != 0; b = model.parent(b)) {
    for (const auto& leg : idx.leg_joints)
      if (std::find(leg.begin(), leg.end(), b - 1) != leg.end())
        fail(d, "imu.frame", d.imu_frame,
             "a link on the base link '" + d.base_link + "' or the upper body (it moves with leg joint '" +
                 model.joint(b - 1).name + "')");
  }
  for (std::size_t k = 0; k < d.upper_body.size(); ++k) {
    const std::string key = "upper_body[" + std::to_string(k) + "]";
    const int j = joint(d.upper_body[k], key);
    if (!used.insert(j).second) fail(d, key, d.upper_body[k], "each joint listed once in legs and upper_body");
    idx.upper_body_joints.push_back(j);
  }
  // Mimic joints outside the legs follow upper-body leaders: robot.yaml need not list them; those
  // it leaves out join the upper body here.
  for (const int m : model.mimic_joints())
    if (used.insert(m).second) idx.upper_body_joints.push_back(m);
  if (!d.upper_body_listed)
    for (int j = 0; j < model.num_joints(); ++j)
      if (used.insert(j).second) idx.upper_body_joints.push_back(j);
  std::string unlisted;
  for (int j = 0; j < model.num_joints(); ++j)
    if (used.count(j) == 0) unlisted += (unlisted.empty() ? "" : ", ") + model.joint(j).name;
  if (!unlisted.empty())
    fail(d, "upper_body", unlisted, "every joint of the URDF " + urdf + " in legs or upper_body (these are in neither)");

  idx.nominal_q = model.neutral_configuration();
  for (int j = 0; j < model.num_joints(); ++j) idx.nominal_q(7 + j) = 0.0;
  for (const auto& [name, value] : d.nominal_posture) {
    const std::string key = "nominal_posture." + name;
    const int j = joint(name, key);
    const JointInfo& info = model.joint(j);
    if (info.is_mimic())
      fail(d, key, name, "an independent joint (it mimics '" + model.joint(info.mimic_leader).name +
                             "' and follows its angle; give that joint's angle)");
    if (value < info.lower || value > info.upper) {
      std::ostringstream s;
      std::ostringstream v;
      v << value;
      s << "an angle within the joint limits [" << info.lower << ", " << info.upper << "] rad";
      fail(d, key, v.str(), s.str());
    }
    idx.nominal_q(7 + j) = value;
  }
  {
    Eigen::VectorXd v = Eigen::VectorXd::Zero(model.num_joints());
    model.apply_mimic(idx.nominal_q.tail(model.num_joints()), v);
  }
  Data data(model);
  if (forward_kinematics(model, data, idx.nominal_q) != DynamicsStatus::ok)
    throw std::logic_error("forward_kinematics failed on the neutral configuration");
  const double lowest = std::min(data.frame_placement(idx.sole_frames[0]).translation.z(),
                                 data.frame_placement(idx.sole_frames[1]).translation.z());
  idx.nominal_q(2) = -lowest;
  return idx;
}

ModelOptions model_options(const RobotDescription& d) {
  ModelOptions options;
  options.base_link = d.base_link;
  for (const FootDescription& f : d.feet)
    if (f.sole_offset) options.extra_frames.push_back(ExtraFrame{f.sole_frame, f.link, *f.sole_offset});
  return options;
}

Matrix3 sole_aligned_base_rotation(const Model& model, const RobotIndices& indices) {
  Data data(model);
  Eigen::VectorXd q = indices.nominal_q;
  q.segment<4>(3) << 0.0, 0.0, 0.0, 1.0;
  if (forward_kinematics(model, data, q) != DynamicsStatus::ok)
    throw std::logic_error("forward_kinematics failed on the nominal configuration");
  Eigen::Quaterniond a(data.frame_placement(indices.sole_frames[0]).rotation);
  Eigen::Quaterniond b(data.frame_placement(indices.sole_frames[1]).rotation);
  if (a.dot(b) < 0.0) b.coeffs() = -b.coeffs();
  const Eigen::Quaterniond mean = Eigen::Quaterniond(a.coeffs() + b.coeffs()).normalized();
  // The base frame currently in use is body 0; express the result relative to the base link.
  const Matrix3 link_R_base = data.frame_placement(model.frame_id(model.body_link(0))).rotation.transpose();
  const Matrix3 r = link_R_base * mean.toRotationMatrix();
  if (Eigen::AngleAxisd(r).angle() < 1e-9) return Matrix3::Identity();
  return r;
}

Robot load_robot(const std::filesystem::path& yaml_path, const std::optional<std::filesystem::path>& urdf_override) {
  RobotDescription d = load_robot_description(yaml_path);
  if (urdf_override) d.urdf = *urdf_override;
  ModelOptions options = model_options(d);
  const auto build = [&] {
    try {
      return Model::from_urdf_file(d.urdf, options);
    } catch (const std::exception& e) {
      throw std::runtime_error(yaml_path.string() + ": key 'urdf' (" + d.urdf.string() + "): " + e.what());
    }
  };
  Model model = build();
  RobotIndices indices = resolve_robot(d, model);
  // The controller's base frame must point like the soles (x forward, z up) at the nominal posture.
  const Matrix3 rotation = sole_aligned_base_rotation(model, indices);
  if (!rotation.isIdentity(0.0)) {
    options.base_rotation = rotation;
    model = build();
    indices = resolve_robot(d, model);
    indices.base_rotation = rotation;
  }
  return Robot{std::move(d), std::move(model), std::move(indices)};
}

}  // namespace comand::control
