#include "sim/robot_description.hpp"

#include <urdf_model/model.h>
#include <urdf_parser/urdf_parser.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>

#include "sim/mesh.hpp"

namespace comand::sim {
namespace {

[[noreturn]] void fail(const std::filesystem::path& file, const std::string& what) {
  throw std::runtime_error(file.string() + ": " + what);
}

struct TagJoint {
  std::string name;
  std::string type;
};

// Attribute value of `key` inside one start tag's text, "" if absent.
std::string attribute(const std::string& tag, const std::string& key) {
  std::size_t pos = 0;
  while ((pos = tag.find(key, pos)) != std::string::npos) {
    const bool starts = pos > 0 && std::isspace(static_cast<unsigned char>(tag[pos - 1])) != 0;
    std::size_t p = pos + key.size();
    while (p < tag.size() && std::isspace(static_cast<unsigned char>(tag[p])) != 0) ++p;
    if (starts && p < tag.size() && tag[p] == '=') {
      ++p;
      while (p < tag.size() && std::isspace(static_cast<unsigned char>(tag[p])) != 0) ++p;
      if (p < tag.size() && (tag[p] == '"' || tag[p] == '\'')) {
        const char quote = tag[p];
        const std::size_t end = tag.find(quote, p + 1);
        if (end != std::string::npos) return tag.substr(p + 1, end - p - 1);
      }
    }
    pos += key.size();
  }
  return {};
}

// End of the tag starting at `p` ('<'), honouring quoted attribute values; npos if unterminated.
std::size_t tag_end(const std::string& text, std::size_t p) {
  char quote = '\0';
  for (std::size_t i = p + 1; i < text.size(); ++i) {
    const char c = text[i];
    if (quote != '\0') {
      if (c == quote) quote = '\0';
    } else if (c == '"' || c == '\'') {
      quote = c;
    } else if (c == '>') {
      return i;
    }
  }
  return std::string::npos;
}

// The <joint> elements that are direct children of <robot>, in document order. An XML element
// walk (depth counted over start/end tags; comments, CDATA, declarations skipped), so joints
// named inside <transmission> or <gazebo> blocks are not counted.
std::vector<TagJoint> scan_joint_tags(const std::filesystem::path& urdf) {
  std::ifstream in(urdf);
  if (!in) fail(urdf, "cannot open URDF");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  std::vector<TagJoint> out;
  int depth = 0;
  for (std::size_t p = text.find('<'); p != std::string::npos; p = text.find('<', p + 1)) {
    if (text.compare(p, 4, "<!--") == 0) {
      const std::size_t e = text.find("-->", p + 4);
      if (e == std::string::npos) break;
      p = e + 2;
      continue;
    }
    if (text.compare(p, 9, "<![CDATA[") == 0) {
      const std::size_t e = text.find("]]>", p + 9);
      if (e == std::string::npos) break;
      p = e + 2;
      continue;
    }
    const std::size_t end = tag_end(text, p);
    if (end == std::string::npos) break;
    if (text[p + 1] == '?' || text[p + 1] == '!') {
      p = end;
      continue;
    }
    if (text[p + 1] == '/') {
      --depth;
      p = end;
      continue;
    }
    const std::string tag = text.substr(p, end - p);
    const bool self_closing = end > p && text[end - 1] == '/';
    std::size_t name_end = 1;
    while (name_end < tag.size() && std::isspace(static_cast<unsigned char>(tag[name_end])) == 0 && tag[name_end] != '/')
      ++name_end;
    if (depth == 1 && tag.substr(1, name_end - 1) == "joint") out.push_back({attribute(tag, "name"), attribute(tag, "type")});
    if (!self_closing) ++depth;
    p = end;
  }
  return out;
}

Quat normalized(double x, double y, double z, double w) {
  const double n = std::sqrt(x * x + y * y + z * z + w * w);
  if (!(n > 0.0)) return {0.0, 0.0, 0.0, 1.0};
  return {x / n, y / n, z / n, w / n};
}

Pose to_pose(const urdf::Pose& p) {
  Pose out;
  out.translation = {p.position.x, p.position.y, p.position.z};
  out.rotation = normalized(p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w);
  return out;
}

// URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll).
Quat quat_from_rpy(double r, double p, double y) {
  const double cr = std::cos(0.5 * r), sr = std::sin(0.5 * r);
  const double cp = std::cos(0.5 * p), sp = std::sin(0.5 * p);
  const double cy = std::cos(0.5 * y), sy = std::sin(0.5 * y);
  return normalized(sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
                    cr * cp * cy + sr * sp * sy);
}

std::string yaml_where(const std::filesystem::path& file, const std::string& key) {
  return file.string() + ": key '" + key + "'";
}

std::string read_string(const YAML::Node& node, const std::filesystem::path& file,
                        const std::string& key) {
  if (!node || !node.IsScalar())
    throw std::runtime_error(yaml_where(file, key) + ": expected a string");
  return node.as<std::string>();
}

double read_double(const YAML::Node& node, const std::filesystem::path& file,
                   const std::string& key) {
  if (!node || !node.IsScalar())
    throw std::runtime_error(yaml_where(file, key) + ": expected a number");
  try {
    return node.as<double>();
  } catch (const YAML::Exception&) {
    throw std::runtime_error(yaml_where(file, key) + ": value '" + node.Scalar() +
                             "' is not a number");
  }
}

Vec3 read_vec3(const YAML::Node& node, const std::filesystem::path& file, const std::string& key) {
  if (!node || !node.IsSequence() || node.size() != 3)
    throw std::runtime_error(yaml_where(file, key) + ": expected a list of 3 numbers");
  Vec3 v{};
  for (std::size_t i = 0; i < 3; ++i) v[i] = read_double(node[i], file, key + "[" + std::to_string(i) + "]");
  return v;
}

// {xyz: [..], rpy: [..]} (both optional, default 0).
Pose read_pose(const YAML::Node& node, const std::filesystem::path& file, const std::string& key) {
  Pose p;
  if (node["xyz"]) p.translation = read_vec3(node["xyz"], file, key + ".xyz");
  if (node["rpy"]) {
    const Vec3 r = read_vec3(node["rpy"], file, key + ".rpy");
    p.rotation = quat_from_rpy(r[0], r[1], r[2]);
  }
  return p;
}

SoleRectangle read_sole(const YAML::Node& node, const std::filesystem::path& file, const std::string& key) {
  SoleRectangle s;
  s.x_min_m = read_double(node["x_min"], file, key + ".x_min");
  s.x_max_m = read_double(node["x_max"], file, key + ".x_max");
  s.y_min_m = read_double(node["y_min"], file, key + ".y_min");
  s.y_max_m = read_double(node["y_max"], file, key + ".y_max");
  if (!(s.x_min_m < s.x_max_m) || !(s.y_min_m < s.y_max_m))
    throw std::runtime_error(yaml_where(file, key) + ": expected x_min < x_max and y_min < y_max");
  return s;
}

}  // namespace

int RobotDescription::link_index(const std::string& link_name) const noexcept {
  for (std::size_t i = 0; i < links.size(); ++i)
    if (links[i].name == link_name) return static_cast<int>(i);
  return -1;
}

int RobotDescription::joint_index(const std::string& joint_name) const noexcept {
  for (std::size_t i = 0; i < joint_names.size(); ++i)
    if (joint_names[i] == joint_name) return static_cast<int>(i);
  return -1;
}

double RobotDescription::total_mass_kg() const noexcept {
  double m = 0.0;
  for (const auto& l : links) m += l.mass_kg;
  return m;
}

std::vector<std::string> urdf_movable_joint_order(const std::filesystem::path& urdf) {
  std::vector<std::string> out;
  for (const auto& j : scan_joint_tags(urdf))
    if (j.type == "revolute" || j.type == "continuous" || j.type == "prismatic") out.push_back(j.name);
  return out;
}

namespace {

// The joint part of a link description (urdfdom joint -> kind, axis, limits, dynamics).
void read_joint(const urdf::Joint& j, const std::filesystem::path& urdf_path, LinkDescription& ld) {
  ld.joint_name = j.name;
  ld.joint_origin = to_pose(j.parent_to_joint_origin_transform);
  const std::string where = "joint '" + j.name + "'";
  if (j.mimic) {
    if (j.type == urdf::Joint::FIXED)
      fail(urdf_path, where + " is fixed and mimics '" + j.mimic->joint_name +
                          "': expected a revolute, continuous or prismatic mimic joint");
    if (!std::isfinite(j.mimic->multiplier) || !std::isfinite(j.mimic->offset) || j.mimic->multiplier == 0.0)
      fail(urdf_path, where + " <mimic joint='" + j.mimic->joint_name + "' multiplier='" +
                          std::to_string(j.mimic->multiplier) + "' offset='" + std::to_string(j.mimic->offset) +
                          "'>: expected a finite, non-zero multiplier and a finite offset (a multiplier of 0 is a fixed joint)");
    ld.mimic_joint = j.mimic->joint_name;
    ld.mimic_multiplier = j.mimic->multiplier;
    ld.mimic_offset = j.mimic->offset;
  }
  switch (j.type) {
    case urdf::Joint::FIXED:
      ld.joint_kind = JointKind::fixed;
      return;
    case urdf::Joint::REVOLUTE:
      ld.joint_kind = JointKind::revolute;
      break;
    case urdf::Joint::CONTINUOUS:
      ld.joint_kind = JointKind::continuous;
      break;
    case urdf::Joint::PRISMATIC:
      ld.joint_kind = JointKind::prismatic;
      break;
    default:
      fail(urdf_path, where + ": type " + (j.type == urdf::Joint::FLOATING ? "floating" : "planar") +
                          " is not supported inside the tree (the floating base is the simulator's own)");
  }
  const double n = std::sqrt(j.axis.x * j.axis.x + j.axis.y * j.axis.y + j.axis.z * j.axis.z);
  if (!(n > 1e-9)) fail(urdf_path, where + ": zero axis");
  ld.axis = {j.axis.x / n, j.axis.y / n, j.axis.z / n};
  if (ld.joint_kind == JointKind::continuous) {
    ld.lower_rad = -std::numeric_limits<double>::infinity();
    ld.upper_rad = std::numeric_limits<double>::infinity();
  } else {
    if (!j.limits) fail(urdf_path, where + ": " + (ld.joint_kind == JointKind::prismatic ? "prismatic" : "revolute") + " without <limit>");
    ld.lower_rad = j.limits->lower;
    ld.upper_rad = j.limits->upper;
    if (!(ld.lower_rad <= ld.upper_rad))
      fail(urdf_path, where + ": lower limit " + std::to_string(ld.lower_rad) + " above upper " +
                          std::to_string(ld.upper_rad));
  }
  if (j.limits) {
    ld.effort_nm = j.limits->effort;
    ld.velocity_rad_s = j.limits->velocity;
  } else {
    ld.effort_nm = std::numeric_limits<double>::infinity();  // a continuous joint without <limit>
  }
  if (!(ld.effort_nm > 0.0) && ld.mimic_joint.empty())  // a mimic joint has no actuator
    fail(urdf_path, where + ": effort limit must be > 0 (the simulated actuator's torque limit), got " +
                        std::to_string(ld.effort_nm) +
                        "; a passive joint of a closed linkage that the URDF cuts open has no actuator: give it a <mimic> "
                        "relation to the joint that moves it");
  if (j.dynamics) {
    ld.damping_nms_rad = j.dynamics->damping;
    ld.friction_nm = j.dynamics->friction;
  }
  if (ld.damping_nms_rad < 0.0 || ld.friction_nm < 0.0)
    fail(urdf_path, where + ": negative damping or friction");
}

}  // namespace

namespace {

// Every mimic joint onto its independent leader (the model's rules, control/model.cpp): chains
// composed, a missing or fixed leader and a cycle are errors naming the joints.
void resolve_mimics(RobotDescription& d, const std::filesystem::path& urdf_path, const urdf::ModelInterface& urdf) {
  const auto link_of = [&](std::size_t j) -> const LinkDescription& {
    return d.links[static_cast<std::size_t>(d.joint_link[j])];
  };
  for (std::size_t j = 0; j < d.joint_names.size(); ++j) {
    if (link_of(j).mimic_joint.empty()) continue;
    MimicJoint m;
    m.joint = static_cast<int>(j);
    std::vector<std::size_t> chain;
    std::size_t at = j;
    while (!link_of(at).mimic_joint.empty()) {
      chain.push_back(at);
      const LinkDescription& l = link_of(at);
      const int leader = d.joint_index(l.mimic_joint);
      const std::string where = "joint '" + l.joint_name + "' mimics '" + l.mimic_joint + "'";
      if (leader < 0) {
        if (urdf.getJoint(l.mimic_joint))
          fail(urdf_path, where + ", which is not a movable joint (fixed or floating); expected a revolute, "
                                  "continuous or prismatic joint to follow");
        fail(urdf_path, where + ": no joint of that name in the URDF");
      }
      m.offset += m.multiplier * l.mimic_offset;
      m.multiplier *= l.mimic_multiplier;
      at = static_cast<std::size_t>(leader);
      if (std::find(chain.begin(), chain.end(), at) != chain.end()) {
        std::string names;
        for (std::size_t c : chain) names += "'" + d.joint_names[c] + "' -> ";
        fail(urdf_path, "joint '" + d.joint_names[j] + "': mimic cycle " + names + "'" + d.joint_names[at] +
                            "'; expected every chain of mimic joints to end at an independent joint");
      }
    }
    m.leader = static_cast<int>(at);
    d.mimics.push_back(m);
  }
}

}  // namespace

void RobotDescription::apply_mimic(std::vector<double>& q, bool rates) const noexcept {
  for (const MimicJoint& m : mimics)
    q[static_cast<std::size_t>(m.joint)] = m.multiplier * q[static_cast<std::size_t>(m.leader)] + (rates ? 0.0 : m.offset);
}

RobotDescription load_urdf_description(const std::filesystem::path& urdf_path, const MeshOptions& meshes) {
  const urdf::ModelInterfaceSharedPtr model = urdf::parseURDFFile(urdf_path.string());
  if (!model) fail(urdf_path, "urdfdom could not parse the URDF");
  const auto tags = scan_joint_tags(urdf_path);
  std::map<std::string, std::size_t> doc_index;
  for (std::size_t i = 0; i < tags.size(); ++i) doc_index[tags[i].name] = i;
  if (tags.size() != model->joints_.size())
    fail(urdf_path, "found " + std::to_string(tags.size()) + " <joint> elements under <robot> but urdfdom parsed " +
                        std::to_string(model->joints_.size()) + " joints");

  RobotDescription d;
  d.name = model->getName();
  d.urdf_path = urdf_path;
  const urdf::LinkConstSharedPtr root = model->getRoot();
  if (!root) fail(urdf_path, "no root link");
  const std::filesystem::path urdf_dir = urdf_path.parent_path();

  // Depth-first, children in URDF document order of their joints.
  std::function<void(const urdf::LinkConstSharedPtr&, int)> visit =
      [&](const urdf::LinkConstSharedPtr& link, int parent) {
        LinkDescription ld;
        ld.name = link->name;
        ld.parent = parent;
        if (parent >= 0) read_joint(*link->parent_joint, urdf_path, ld);
        if (link->inertial) {
          const auto& in = *link->inertial;
          ld.mass_kg = in.mass;
          ld.inertial_origin = to_pose(in.origin);
          ld.inertia_kgm2 = {in.ixx, in.ixy, in.ixz, in.iyy, in.iyz, in.izz};
          if (!(ld.mass_kg >= 0.0))
            fail(urdf_path, "link '" + link->name + "': negative mass");
        }
        for (const auto& c : link->collision_array) {
          if (!c || !c->geometry) continue;
          CollisionPrimitive prim;
          prim.origin = to_pose(c->origin);
          switch (c->geometry->type) {
            case urdf::Geometry::BOX: {
              const auto b = std::dynamic_pointer_cast<urdf::Box>(c->geometry);
              prim.kind = CollisionPrimitive::Kind::box;
              prim.box_size_m = {b->dim.x, b->dim.y, b->dim.z};
              break;
            }
            case urdf::Geometry::CYLINDER: {
              const auto cy = std::dynamic_pointer_cast<urdf::Cylinder>(c->geometry);
              prim.kind = CollisionPrimitive::Kind::cylinder;
              prim.radius_m = cy->radius;
              prim.length_m = cy->length;
              break;
            }
            case urdf::Geometry::SPHERE: {
              const auto s = std::dynamic_pointer_cast<urdf::Sphere>(c->geometry);
              prim.kind = CollisionPrimitive::Kind::sphere;
              prim.radius_m = s->radius;
              break;
            }
            case urdf::Geometry::MESH: {
              const auto m = std::dynamic_pointer_cast<urdf::Mesh>(c->geometry);
              prim.kind = CollisionPrimitive::Kind::convex_hull;
              const auto file = resolve_mesh_path(m->filename, urdf_dir, meshes.search_paths);
              if (!file) {
                const std::string what = "link '" + link->name + "': collision mesh '" + m->filename +
                                         "' not found (searched the URDF's folder and " +
                                         std::to_string(meshes.search_paths.size()) +
                                         " robot.yaml meshes.paths; package://PKG/x is DIR/PKG/x or DIR/x)";
                if (meshes.missing == MeshOptions::Missing::error)
                  fail(urdf_path, what + "; give robot.yaml meshes.paths, or collision_boxes." + link->name +
                                         " to replace it by a box, or drop meshes.missing: error to leave it out with a warning");
                d.warnings.push_back(urdf_path.string() + ": " + what + ": collision left out");
                ld.missing_meshes.push_back(m->filename);
                continue;
              }
              prim.mesh_file = *file;
              try {
                prim.points_m = load_mesh_vertices(*file, {m->scale.x, m->scale.y, m->scale.z});
              } catch (const std::exception& e) {
                fail(urdf_path, "link '" + link->name + "': collision mesh: " + e.what());
              }
              break;
            }
            default:
              fail(urdf_path, "link '" + link->name + "': unknown collision geometry");
          }
          ld.collisions.push_back(std::move(prim));
        }
        const int self = static_cast<int>(d.links.size());
        d.links.push_back(std::move(ld));
        std::vector<urdf::LinkConstSharedPtr> children(link->child_links.begin(),
                                                       link->child_links.end());
        std::sort(children.begin(), children.end(), [&](const auto& a, const auto& b) {
          return doc_index.at(a->parent_joint->name) < doc_index.at(b->parent_joint->name);
        });
        for (const auto& c : children) visit(c, self);
      };
  visit(root, -1);

  for (const auto& j : tags) {
    if (j.type != "revolute" && j.type != "continuous" && j.type != "prismatic") continue;
    d.joint_names.push_back(j.name);
    int link = -1;
    for (std::size_t i = 0; i < d.links.size(); ++i)
      if (d.links[i].joint_name == j.name) link = static_cast<int>(i);
    if (link < 0) fail(urdf_path, "joint '" + j.name + "' is not in the tree under the root link");
    d.joint_link.push_back(link);
  }
  resolve_mimics(d, urdf_path, *model);
  d.nominal_posture_rad.assign(d.joint_names.size(), 0.0);
  d.apply_mimic(d.nominal_posture_rad);
  return d;
}

namespace {

const std::vector<std::string> kRobotYamlKeys = {"name", "urdf", "base_link", "imu", "legs", "upper_body", "feet", "controller",
                                                 "sole", "nominal_posture", "meshes", "collision_boxes"};

MeshOptions read_mesh_options(const YAML::Node& root, const std::filesystem::path& robot_yaml) {
  MeshOptions m;
  const YAML::Node node = root["meshes"];
  if (!node) return m;
  if (!node.IsMap()) throw std::runtime_error(yaml_where(robot_yaml, "meshes") + ": expected a mapping {paths, missing}");
  for (const auto& kv : node) {
    const std::string k = kv.first.as<std::string>();
    if (k != "paths" && k != "missing")
      throw std::runtime_error(yaml_where(robot_yaml, "meshes." + k) + ": unknown key (expected paths, missing)");
  }
  if (const YAML::Node paths = node["paths"]; paths) {
    if (!paths.IsSequence()) throw std::runtime_error(yaml_where(robot_yaml, "meshes.paths") + ": expected a list of folders");
    for (std::size_t i = 0; i < paths.size(); ++i) {
      const std::filesystem::path p = read_string(paths[i], robot_yaml, "meshes.paths[" + std::to_string(i) + "]");
      m.search_paths.push_back(p.is_absolute() ? p : robot_yaml.parent_path() / p);
    }
  }
  if (const YAML::Node missing = node["missing"]; missing) {
    const std::string v = read_string(missing, robot_yaml, "meshes.missing");
    // `skip` is the older name of `warn` (robot.yaml files written before warn became the default).
    if (v != "warn" && v != "error" && v != "skip")
      throw std::runtime_error(yaml_where(robot_yaml, "meshes.missing") + ": value '" + v + "': expected warn or error");
    m.missing = v == "error" ? MeshOptions::Missing::error : MeshOptions::Missing::warn;
  }
  return m;
}

// True when a movable joint lies between `link` and the URDF root.
bool behind_movable_joint(const RobotDescription& d, int link) {
  for (int l = link; l > 0; l = d.links[static_cast<std::size_t>(l)].parent)
    if (is_movable(d.links[static_cast<std::size_t>(l)].joint_kind)) return true;
  return false;
}

}  // namespace

RobotDescription load_robot_description(const std::filesystem::path& robot_yaml) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(robot_yaml.string());
  } catch (const YAML::Exception& e) {
    fail(robot_yaml, std::string("cannot read YAML: ") + e.what());
  }
  if (!root.IsMap()) fail(robot_yaml, "expected a mapping at the top level");
  for (const auto& kv : root) {
    const std::string k = kv.first.as<std::string>();
    if (std::find(kRobotYamlKeys.begin(), kRobotYamlKeys.end(), k) == kRobotYamlKeys.end())
      throw std::runtime_error(yaml_where(robot_yaml, k) + ": unknown key");
  }
  const std::filesystem::path urdf_name = read_string(root["urdf"], robot_yaml, "urdf");
  const std::filesystem::path urdf = urdf_name.is_absolute() ? urdf_name : robot_yaml.parent_path() / urdf_name;
  const MeshOptions meshes = read_mesh_options(root, robot_yaml);
  RobotDescription d = load_urdf_description(urdf, meshes);

  // collision_boxes: LINK: {size: [x, y, z], xyz: [...], rpy: [...]} replaces the link's collisions.
  if (const YAML::Node boxes = root["collision_boxes"]; boxes) {
    if (!boxes.IsMap()) throw std::runtime_error(yaml_where(robot_yaml, "collision_boxes") + ": expected a mapping link -> {size, xyz, rpy}");
    for (const auto& kv : boxes) {
      const std::string link = kv.first.as<std::string>();
      const std::string key = "collision_boxes." + link;
      const int k = d.link_index(link);
      if (k < 0) throw std::runtime_error(yaml_where(robot_yaml, key) + ": '" + link + "' is not a link of " + urdf.string());
      for (const auto& e : kv.second) {
        const std::string ek = e.first.as<std::string>();
        if (ek != "size" && ek != "xyz" && ek != "rpy")
          throw std::runtime_error(yaml_where(robot_yaml, key + "." + ek) + ": unknown key (expected size, xyz, rpy)");
      }
      CollisionPrimitive box;
      box.kind = CollisionPrimitive::Kind::box;
      box.box_size_m = read_vec3(kv.second["size"], robot_yaml, key + ".size");
      for (double s : box.box_size_m)
        if (!(s > 0.0)) throw std::runtime_error(yaml_where(robot_yaml, key + ".size") + ": expected positive edge lengths");
      box.origin = read_pose(kv.second, robot_yaml, key);
      d.links[static_cast<std::size_t>(k)].collisions = {box};
      d.links[static_cast<std::size_t>(k)].missing_meshes.clear();
      // The box replaces the link's mesh: its "left out" warning no longer holds.
      const std::string left_out = d.urdf_path.string() + ": link '" + link + "': collision mesh '";
      std::erase_if(d.warnings, [&](const std::string& w) { return w.starts_with(left_out); });
    }
  }

  const std::string base = read_string(root["base_link"], robot_yaml, "base_link");
  d.base_link = d.link_index(base);
  if (d.base_link < 0)
    throw std::runtime_error(yaml_where(robot_yaml, "base_link") + ": value '" + base + "' is not a link of " + urdf.string());
  if (behind_movable_joint(d, d.base_link))
    throw std::runtime_error(yaml_where(robot_yaml, "base_link") + ": value '" + base +
                             "': expected the URDF root link '" + d.links[0].name +
                             "' or a link fixed to it (it is behind a movable joint; re-rooting is not supported)");
  auto require_link = [&](const std::string& name, const std::string& key) {
    if (d.link_index(name) < 0)
      throw std::runtime_error(yaml_where(robot_yaml, key) + ": value '" + name +
                               "' is not a link of " + urdf.string());
  };
  d.imu_frame = read_string(root["imu"]["frame"], robot_yaml, "imu.frame");
  require_link(d.imu_frame, "imu.frame");
  for (const char* side : {"left", "right"}) {
    const std::string key = std::string("feet.") + side;
    const YAML::Node node = root["feet"][side];
    FootDescription f;
    f.link = read_string(node["link"], robot_yaml, key + ".link");
    f.sole_frame = read_string(node["sole_frame"], robot_yaml, key + ".sole_frame");
    require_link(f.link, key + ".link");
    if (const YAML::Node offset = node["sole_offset"]; offset) {
      // A sole frame that is not a URDF link: a massless frame fixed to the foot link.
      if (d.link_index(f.sole_frame) >= 0)
        throw std::runtime_error(yaml_where(robot_yaml, key + ".sole_frame") + ": value '" + f.sole_frame +
                                 "' is already a link of " + urdf.string() + " (with sole_offset it names a new frame)");
      LinkDescription frame;
      frame.name = f.sole_frame;
      frame.parent = d.link_index(f.link);
      frame.joint_kind = JointKind::fixed;
      frame.joint_name = f.sole_frame + "_fixed";
      frame.joint_origin = read_pose(offset, robot_yaml, key + ".sole_offset");
      d.links.push_back(frame);
    } else {
      require_link(f.sole_frame, key + ".sole_frame");
    }
    (std::string(side) == "left" ? d.left_foot : d.right_foot) = f;
  }
  const YAML::Node sole = root["sole"];
  if (sole && sole["left"]) {
    d.soles[0] = read_sole(sole["left"], robot_yaml, "sole.left");
    d.soles[1] = read_sole(sole["right"], robot_yaml, "sole.right");
  } else {
    d.soles[0] = d.soles[1] = read_sole(sole, robot_yaml, "sole");
  }
  // A foot collides through the shapes merged into its body (its link and the links fixed to the
  // same movable ancestor): it must have some.
  const auto body_of = [&](int link) {
    while (link > 0 && !is_movable(d.links[static_cast<std::size_t>(link)].joint_kind))
      link = d.links[static_cast<std::size_t>(link)].parent;
    return link;
  };
  // A foot without its collision mesh would stand on the rest of its shapes or sink: never left out.
  for (int f = 0; f < 2; ++f) {
    const std::string key = std::string("feet.") + (f == 0 ? "left" : "right") + ".link";
    const int body = body_of(d.link_index(d.foot(f).link));
    bool any = false;
    for (std::size_t k = 0; k < d.links.size(); ++k) {
      if (body_of(static_cast<int>(k)) != body) continue;
      const LinkDescription& l = d.links[k];
      if (!l.missing_meshes.empty())
        throw std::runtime_error(yaml_where(robot_yaml, key) + ": foot '" + d.foot(f).link + "': link '" + l.name +
                                 "': collision mesh '" + l.missing_meshes.front() + "' not found (searched the URDF's folder and " +
                                 std::to_string(meshes.search_paths.size()) + " robot.yaml meshes.paths); a foot's collision "
                                 "is never left out: give robot.yaml meshes.paths to find it, or give the foot a box: "
                                 "collision_boxes: {" + l.name + ": {size: [x, y, z], xyz: [..], rpy: [..]}}");
      any = any || !l.collisions.empty();
    }
    if (!any)
      throw std::runtime_error(yaml_where(robot_yaml, key) + ": foot '" + d.foot(f).link +
                               "' has no collision shape; give it a box: "
                               "collision_boxes: {" + d.foot(f).link + ": {size: [x, y, z], xyz: [..], rpy: [..]}}");
  }

  if (const YAML::Node posture = root["nominal_posture"]; posture) {
    if (!posture.IsMap())
      throw std::runtime_error(yaml_where(robot_yaml, "nominal_posture") + ": expected a map");
    for (const auto& kv : posture) {
      const std::string name = kv.first.as<std::string>();
      const int j = d.joint_index(name);
      if (j < 0)
        throw std::runtime_error(yaml_where(robot_yaml, "nominal_posture." + name) +
                                 ": not a movable joint of " + urdf.string());
      if (!d.links[static_cast<std::size_t>(d.joint_link[static_cast<std::size_t>(j)])].mimic_joint.empty())
        throw std::runtime_error(yaml_where(robot_yaml, "nominal_posture." + name) + ": joint '" + name + "' mimics '" +
                                 d.links[static_cast<std::size_t>(d.joint_link[static_cast<std::size_t>(j)])].mimic_joint +
                                 "' and follows its angle; give that joint's angle");
      d.nominal_posture_rad[static_cast<std::size_t>(j)] =
          read_double(kv.second, robot_yaml, "nominal_posture." + name);
    }
  }
  d.apply_mimic(d.nominal_posture_rad);
  return d;
}

}  // namespace comand::sim
