// coman-model: inspect a robot model and evaluate its dynamics from the command line.
//
//   coman-model info URDF [--robot robot.yaml] [--base-link LINK] [--json]
//   coman-model check robot.yaml [--json]
//   coman-model dynamics URDF [--robot robot.yaml] [--q ...] [--v ...] [--state state.json]
//                             [--frames a,b|all] [--normalize]
//
// Conventions (docs/model.md): q = [x y z, qx qy qz qw, joints in model order], v = [base linear,
// base angular (base frame), joint rates]. Matrices are printed as lists of rows.

#include "control/controller.hpp"
#include "control/dynamics.hpp"
#include "control/model.hpp"
#include "control/params.hpp"
#include "control/robot_description.hpp"
#include "daemon/tools/tool_cli.hpp"
#include "sim/robot_description.hpp"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <numbers>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using comand::control::Data;
using comand::control::DynamicsStatus;
using comand::control::Model;
using comand::control::ModelOptions;
using comand::control::ReferenceFrame;
using comand::control::Robot;
using nlohmann::json;

// An input error: printed as "coman-model: ..." with exit code 1 (daemon/tools/tool_cli.hpp).
struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

json matrix_json(const Eigen::MatrixXd& m) {
  json rows = json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    json row = json::array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    rows.push_back(row);
  }
  return rows;
}

json vector_json(const Eigen::VectorXd& v) {
  json out = json::array();
  for (Eigen::Index k = 0; k < v.size(); ++k) out.push_back(v(k));
  return out;
}

struct Loaded {
  std::optional<Robot> robot;
  std::optional<Model> model;
  [[nodiscard]] const Model& get() const { return robot ? robot->model : *model; }
};

Loaded load(const std::string& urdf, const std::string& robot_yaml, const std::string& base_link) {
  Loaded out;
  if (!robot_yaml.empty()) {
    std::optional<std::filesystem::path> override_urdf;
    if (!urdf.empty()) override_urdf = urdf;
    out.robot = comand::control::load_robot(robot_yaml, override_urdf);
  } else {
    if (urdf.empty()) throw InputError("give a URDF file or --robot robot.yaml");
    ModelOptions options;
    options.base_link = base_link;
    out.model = Model::from_urdf_file(urdf, options);
  }
  return out;
}

Eigen::VectorXd default_q(const Loaded& l) {
  return l.robot ? l.robot->indices.nominal_q : l.get().neutral_configuration();
}

std::string joint_order_help(const Model& m) {
  return "7 base values (x y z qx qy qz qw) then " + std::to_string(m.num_joints()) +
         " joint positions in model order (see `coman-model info`)";
}

int run_info(const std::string& urdf, const std::string& robot_yaml, const std::string& base_link, bool as_json) {
  const Loaded l = load(urdf, robot_yaml, base_link);
  const Model& m = l.get();
  Data data(m);
  const Eigen::VectorXd q = default_q(l);
  if (comand::control::forward_kinematics(m, data, q) != DynamicsStatus::ok ||
      comand::control::center_of_mass(m, data) != DynamicsStatus::ok)
    throw std::runtime_error("forward kinematics failed at the nominal posture");
  json out;
  out["name"] = m.name();
  out["source"] = m.source();
  out["base_link"] = m.body_link(0);
  out["nq"] = m.nq();
  out["nv"] = m.nv();
  out["total_mass_kg"] = m.total_mass();
  out["com_at_nominal_m"] = {data.com().x(), data.com().y(), data.com().z()};
  out["nominal_q"] = vector_json(q);
  out["nominal_from"] = l.robot ? "robot.yaml nominal_posture, lower sole at z = 0" : "neutral configuration (joints 0, base at origin)";
  json joints = json::array();
  for (int j = 0; j < m.num_joints(); ++j) {
    const auto& info = m.joint(j);
    joints.push_back({{"index", j}, {"q_index", 7 + j}, {"v_index", 6 + j}, {"name", info.name},
                      {"type", comand::control::to_string(info.type)}, {"parent_link", info.parent_link},
                      {"child_link", info.child_link}, {"lower", std::isfinite(info.lower) ? json(info.lower) : json(nullptr)},
                      {"upper", std::isfinite(info.upper) ? json(info.upper) : json(nullptr)},
                      {"velocity_limit", info.velocity_limit}, {"effort_limit", info.effort_limit},
                      {"body_mass_kg", m.body_mass(j + 1)}});
    if (info.is_mimic())
      joints.back()["mimic"] = {{"leader", m.joint(info.mimic_leader).name}, {"multiplier", info.mimic_multiplier},
                                {"offset", info.mimic_offset}};
  }
  out["joints"] = joints;
  json frames = json::array();
  for (int f = 0; f < m.num_frames(); ++f) {
    const auto& fr = m.frame(f);
    frames.push_back({{"index", f}, {"name", fr.name}, {"body", fr.body}, {"body_link", m.body_link(fr.body)}});
  }
  out["frames"] = frames;
  out["warnings"] = m.warnings();
  if (l.robot) {
    const auto& d = l.robot->description;
    std::vector<std::string> upper;  // as resolved: robot.yaml's list, mimic joints, or all outside the legs
    for (const int j : l.robot->indices.upper_body_joints) upper.push_back(m.joint(j).name);
    out["robot"] = {{"file", d.source.string()}, {"name", d.name}, {"imu_frame", d.imu_frame},
                    {"legs", {{"left", d.legs[0]}, {"right", d.legs[1]}}}, {"upper_body", upper},
                    {"soles", {d.feet[0].sole_frame, d.feet[1].sole_frame}},
                    {"sole_rectangle_m", {{"x_min", d.sole.x_min_m}, {"x_max", d.sole.x_max_m},
                                          {"y_min", d.sole.y_min_m}, {"y_max", d.sole.y_max_m}}}};
  }
  if (as_json) {
    std::cout << out.dump(2) << "\n";
    return 0;
  }
  std::printf("model %s (%s), floating base at link %s\n", m.name().c_str(), m.source().c_str(), m.body_link(0).c_str());
  std::printf("nq = %d, nv = %d, %d joints, %d bodies, %d frames\n", m.nq(), m.nv(), m.num_joints(), m.num_bodies(), m.num_frames());
  std::printf("\n%-4s %-4s %-4s %-16s %-10s %-16s %-16s %10s %10s %9s\n", "j", "q", "v", "joint", "type", "parent link",
              "child link", "lower", "upper", "mass kg");
  for (int j = 0; j < m.num_joints(); ++j) {
    const auto& info = m.joint(j);
    std::printf("%-4d %-4d %-4d %-16s %-10s %-16s %-16s %10.4f %10.4f %9.4f\n", j, 7 + j, 6 + j, info.name.c_str(),
                comand::control::to_string(info.type), info.parent_link.c_str(), info.child_link.c_str(), info.lower,
                info.upper, m.body_mass(j + 1));
  }
  for (const int j : m.mimic_joints()) {
    const auto& info = m.joint(j);
    std::printf("mimic: %s = %g * %s + %g (no actuator: follows its leader)\n", info.name.c_str(), info.mimic_multiplier,
                m.joint(info.mimic_leader).name.c_str(), info.mimic_offset);
  }
  std::printf("\nbase body mass %.4f kg (links fixed to %s)\n", m.body_mass(0), m.body_link(0).c_str());
  std::printf("frames (link -> body link):");
  for (int f = 0; f < m.num_frames(); ++f)
    std::printf("%s %s->%s", f % 4 == 0 ? "\n " : ",", m.frame(f).name.c_str(), m.body_link(m.frame(f).body).c_str());
  std::printf("\n\ntotal mass %.6f kg\n", m.total_mass());
  std::printf("CoM at the %s: [%.6f, %.6f, %.6f] m (world)\n", l.robot ? "nominal posture (robot.yaml, lower sole at z = 0)" : "neutral configuration",
              data.com().x(), data.com().y(), data.com().z());
  for (const std::string& w : m.warnings()) std::printf("warning: %s\n", w.c_str());
  return 0;
}

std::vector<double> numbers_from_json(const json& j, const std::string& what) {
  if (!j.is_array()) throw InputError(what + ": expected a list of numbers");
  std::vector<double> out;
  for (const json& x : j) {
    if (!x.is_number()) throw InputError(what + ": element " + x.dump() + " is not a number");
    out.push_back(x.get<double>());
  }
  return out;
}

int run_dynamics(const std::string& urdf, const std::string& robot_yaml, const std::string& base_link,
                 std::vector<double> q_in, std::vector<double> v_in, const std::string& state_file,
                 const std::vector<std::string>& frame_names, bool normalize) {
  const Loaded l = load(urdf, robot_yaml, base_link);
  const Model& m = l.get();
  if (!state_file.empty()) {
    std::ifstream in(state_file);
    if (!in) throw InputError(state_file + ": cannot open state file");
    json state;
    try {
      in >> state;
    } catch (const json::exception& e) {
      throw InputError(state_file + ": not valid JSON: " + e.what());
    }
    if (!state.is_object()) throw InputError(state_file + ": expected an object {\"q\": [...], \"v\": [...]}");
    for (const auto& [key, value] : state.items()) {
      if (key == "q") q_in = numbers_from_json(value, state_file + ": key 'q'");
      else if (key == "v") v_in = numbers_from_json(value, state_file + ": key 'v'");
      else throw InputError(state_file + ": unknown key '" + key + "'; expected 'q' and/or 'v'");
    }
  }
  Eigen::VectorXd q = default_q(l);
  if (!q_in.empty()) {
    if (static_cast<int>(q_in.size()) != m.nq())
      throw InputError("q has " + std::to_string(q_in.size()) + " values; expected nq = " + std::to_string(m.nq()) + ": " +
                       joint_order_help(m));
    q = Eigen::Map<const Eigen::VectorXd>(q_in.data(), m.nq());
  }
  const double norm = q.segment<4>(3).norm();
  if (!std::isfinite(norm) || norm < 1e-9)
    throw InputError("base quaternion (q[3..6] = qx qy qz qw) is zero or not finite");
  if (std::abs(norm - 1.0) > 1e-6) {
    if (!normalize) {
      std::ostringstream s;
      s.precision(10);
      s << "base quaternion (q[3..6] = qx qy qz qw) has norm " << norm << "; expected a unit quaternion (|norm - 1| <= 1e-6) "
        << "or pass --normalize";
      throw InputError(s.str());
    }
  }
  q.segment<4>(3) /= norm;
  Eigen::VectorXd v = Eigen::VectorXd::Zero(m.nv());
  if (!v_in.empty()) {
    if (static_cast<int>(v_in.size()) != m.nv())
      throw InputError("v has " + std::to_string(v_in.size()) + " values; expected nv = " + std::to_string(m.nv()) +
                       ": base linear and angular velocity (base frame) then " + std::to_string(m.num_joints()) + " joint rates");
    v = Eigen::Map<const Eigen::VectorXd>(v_in.data(), m.nv());
  }
  std::vector<int> frames;
  std::vector<std::string> names = frame_names;
  if (names.size() == 1 && names[0] == "all") {
    names.clear();
    for (const auto& f : m.frames()) names.push_back(f.name);
  } else if (names.empty() && l.robot) {
    const auto& d = l.robot->description;
    names = {d.feet[0].sole_frame, d.feet[1].sole_frame, d.feet[0].link, d.feet[1].link, d.imu_frame};
  }
  for (const std::string& n : names) {
    const auto f = m.find_frame(n);
    if (!f) {
      std::string known;
      for (const auto& fr : m.frames()) known += (known.empty() ? "" : ", ") + fr.name;
      throw InputError("unknown frame '" + n + "'; frames (URDF links) are: " + known);
    }
    frames.push_back(*f);
  }

  Data data(m);
  if (comand::control::compute_all_terms(m, data, q, v) != DynamicsStatus::ok)
    throw std::runtime_error("dynamics failed for the given state");
  json out;
  out["model"] = m.name();
  out["nq"] = m.nq();
  out["nv"] = m.nv();
  json joint_names = json::array();
  for (const auto& j : m.joints()) joint_names.push_back(j.name);
  out["joint_names"] = joint_names;
  out["conventions"] = {{"q", "[x y z (world), qx qy qz qw, joints]"},
                        {"v", "[base linear, base angular (both base frame), joint rates]"},
                        {"jacobian_rows", "[linear; angular]"},
                        {"jdot_qdot", "classical acceleration of the frame origin and angular acceleration, world axes, at zero generalized acceleration"}};
  out["q"] = vector_json(q);
  out["v"] = vector_json(v);
  out["total_mass_kg"] = m.total_mass();
  out["M"] = matrix_json(data.mass_matrix());
  out["h"] = vector_json(data.nonlinear_effects());
  out["g"] = vector_json(data.generalized_gravity());
  out["com"] = vector_json(data.com());
  out["com_velocity"] = vector_json(data.com_velocity());
  out["J_com"] = matrix_json(data.com_jacobian());
  comand::control::Vector3 com_bias;
  if (comand::control::com_jdot_qdot(m, data, com_bias) != DynamicsStatus::ok) throw std::runtime_error("com_jdot_qdot failed");
  out["com_jdot_qdot"] = vector_json(com_bias);
  out["centroidal_momentum"] = vector_json(data.centroidal_momentum());
  json fj = json::object();
  comand::control::Matrix6X jac(6, m.nv());
  for (const int f : frames) {
    const auto& placement = data.frame_placement(f);
    json entry;
    entry["position"] = vector_json(placement.translation);
    entry["rotation"] = matrix_json(placement.rotation);
    entry["quaternion_xyzw"] = vector_json(Eigen::Quaterniond(placement.rotation).coeffs());
    if (comand::control::frame_jacobian(m, data, f, ReferenceFrame::local_world_aligned, jac) != DynamicsStatus::ok)
      throw std::runtime_error("frame_jacobian failed");
    entry["jacobian_local_world_aligned"] = matrix_json(jac);
    if (comand::control::frame_jacobian(m, data, f, ReferenceFrame::local, jac) != DynamicsStatus::ok)
      throw std::runtime_error("frame_jacobian failed");
    entry["jacobian_local"] = matrix_json(jac);
    comand::control::Vector6 acc;
    if (comand::control::frame_jdot_qdot(m, data, f, acc) != DynamicsStatus::ok) throw std::runtime_error("frame_jdot_qdot failed");
    entry["jdot_qdot"] = vector_json(acc);
    fj[m.frame(f).name] = entry;
  }
  out["frames"] = fj;
  std::cout << out.dump(2) << "\n";
  return 0;
}

}  // namespace


// `check`: what is missing or suspicious in a robot before anyone runs it. Each finding is an
// error (the robot cannot run as described) or a warning (it may run, but look at it).
struct Finding {
  std::string severity;  // "error" or "warning"
  std::string what;      // "inertia", "limits", "feet", "imu", "model", "simulator", "controller"
  std::string message;
};

int run_check(const std::string& robot_yaml, bool as_json) {
  if (robot_yaml.empty()) throw InputError("check needs a robot.yaml");
  std::vector<Finding> findings;
  const auto add = [&](const char* severity, const char* what, const std::string& message) {
    findings.push_back({severity, what, message});
  };
  // Loading errors (unknown names, bad chains, mimic/floating joints, invalid inertias) are fatal.
  const Robot robot = comand::control::load_robot(robot_yaml);
  const Model& m = robot.model;
  const auto& d = robot.description;
  const auto& idx = robot.indices;
  for (const std::string& w : m.warnings()) add("warning", "inertia", w);
  // The simulator's reading of the same files (meshes, collision shapes).
  try {
    const comand::sim::RobotDescription sd = comand::sim::load_robot_description(robot_yaml);
    for (const std::string& w : sd.warnings)
      if (std::find(m.warnings().begin(), m.warnings().end(), w) == m.warnings().end()) add("warning", "simulator", w);
  } catch (const std::exception& e) {
    add("error", "simulator", e.what());
  }
  // Mimic joints: dependent coordinates without an actuator, driven through their leader.
  json mimic = json::array();
  for (const int j : m.mimic_joints()) {
    const auto& info = m.joint(j);
    const auto& leader = m.joint(info.mimic_leader);
    mimic.push_back({{"joint", info.name}, {"leader", leader.name}, {"multiplier", info.mimic_multiplier}, {"offset", info.mimic_offset}});
    if (std::isfinite(leader.lower) && std::isfinite(leader.upper) && std::isfinite(info.lower) && std::isfinite(info.upper)) {
      const double a = info.mimic_multiplier * leader.lower + info.mimic_offset;
      const double b = info.mimic_multiplier * leader.upper + info.mimic_offset;
      if (std::min(a, b) < info.lower - 1e-9 || std::max(a, b) > info.upper + 1e-9)
        add("warning", "mimic", "joint '" + info.name + "' mimics '" + leader.name + "': the leader's range [" + std::to_string(leader.lower) + ", " +
                                    std::to_string(leader.upper) + "] moves it over [" + std::to_string(std::min(a, b)) + ", " +
                                    std::to_string(std::max(a, b)) + "], beyond its own limits [" + std::to_string(info.lower) + ", " +
                                    std::to_string(info.upper) + "] (its limit stops the leader there)");
    }
  }
  // Joint limits.
  for (int j = 0; j < m.num_joints(); ++j) {
    const auto& info = m.joint(j);
    if (!(info.effort_limit > 0.0) && !info.is_mimic())
      add("error", "limits", "joint '" + info.name + "': no effort limit (<limit effort>): it is the torque limit of the QP, the simulator and the generated bus plan; "
                             "a joint without an actuator (a passive joint of a closed linkage that the URDF cuts open) cannot be "
                             "controlled: give its drive's effort limit, or a <mimic> relation to the joint that moves it");
    if (!(info.velocity_limit > 0.0)) add("warning", "limits", "joint '" + info.name + "': no velocity limit (<limit velocity>)");
    if (info.type != comand::control::JointType::continuous && !(info.lower < info.upper))
      add("error", "limits", "joint '" + info.name + "': lower limit " + std::to_string(info.lower) + " is not below upper " + std::to_string(info.upper));
    const double q = idx.nominal_q(7 + j);
    // 0.05 rad, or a tenth of a short range (a gripper finger's centimetres).
    const double margin = std::min(0.05, 0.1 * (info.upper - info.lower));
    if (std::isfinite(info.lower) && std::isfinite(info.upper) && (q - info.lower < margin || info.upper - q < margin))
      add("warning", "limits", "joint '" + info.name + "': nominal posture " + std::to_string(q) + " is within " + std::to_string(margin) + " of a limit [" +
                                   std::to_string(info.lower) + ", " + std::to_string(info.upper) + "]");
  }
  // Inertias: light movable bodies.
  for (int b = 1; b < m.num_bodies(); ++b)
    if (m.body_mass(b) < 0.01)
      add("warning", "inertia", "body '" + m.body_link(b) + "' (joint '" + m.joint(b - 1).name + "') has " + std::to_string(m.body_mass(b)) +
                                    " kg: very light bodies make the simulation stiff");
  // Feet at the nominal posture: flat, level, apart; one leg able to carry the robot.
  Data data(m);
  Eigen::VectorXd q = idx.nominal_q;
  if (comand::control::forward_kinematics(m, data, q) != DynamicsStatus::ok)
    throw std::runtime_error("forward kinematics failed at the nominal posture");
  const char* side[2] = {"left", "right"};
  const std::array<Eigen::Vector3d, 2> roll_axes = comand::control::free_roll_axes(robot);
  const double weight = m.total_mass() * m.gravity().norm();
  for (std::size_t f = 0; f < 2; ++f) {
    const auto& sole = data.frame_placement(idx.sole_frames[f]);
    const double tilt = std::acos(std::clamp(sole.rotation(2, 2), -1.0, 1.0));
    if (tilt > 0.01)
      add("warning", "feet", std::string(side[f]) + " sole frame '" + d.feet[f].sole_frame + "' is tilted " + std::to_string(tilt * 180.0 / std::numbers::pi) +
                                 " deg from level at the nominal posture (soles flat: hip + knee + ankle pitch = 0)");
    if (sole.rotation(0, 0) < 0.9)
      add("warning", "feet", std::string(side[f]) + " sole frame '" + d.feet[f].sole_frame + "': its x axis does not point forward (x forward, y left, z up)");
    const auto& r = d.soles[f];
    if (r.x_max_m - r.x_min_m < 0.05 || r.y_max_m - r.y_min_m < 0.03)
      add("warning", "feet", std::string(side[f]) + " sole rectangle is only " + std::to_string(r.x_max_m - r.x_min_m) + " x " +
                                 std::to_string(r.y_max_m - r.y_min_m) + " m");
    // Torques to carry the whole weight on this sole (static, nominal posture).
    comand::control::Matrix6X J(6, m.nv());
    if (comand::control::frame_jacobian(m, data, idx.sole_frames[f], ReferenceFrame::local_world_aligned, J) != DynamicsStatus::ok)
      throw std::runtime_error("frame Jacobian failed at the nominal posture");
    comand::control::Vector6 wrench = comand::control::Vector6::Zero();
    wrench(2) = weight;
    const Eigen::VectorXd tau = J.transpose() * wrench;
    for (int j : idx.leg_joints[f]) {
      const auto& info = m.joint(j);
      const double need = std::abs(tau(6 + j));
      if (info.effort_limit > 0.0 && need > 0.8 * info.effort_limit)
        add("warning", "limits", "joint '" + info.name + "': standing on the " + side[f] + " leg at the nominal posture needs " + std::to_string(need) +
                                     " N m, " + std::to_string(100.0 * need / info.effort_limit) + " % of its effort limit " +
                                     std::to_string(info.effort_limit) + " N m (walking needs more)");
    }
    // A leg of fewer than 6 independent joints cannot move its sole in every direction: the
    // rotations it cannot make without moving the sole are the rotational part of the left null
    // space of its Jacobian (a mimic joint's column folded onto its leader's). About the vertical
    // (no hip yaw) that only stops turning ("turning" below); about a horizontal axis (no ankle
    // roll or pitch) the pelvis' tilt about that axis is tied to where the leg puts the body in
    // single support; the walking controller leaves that rotation out of the stance foot's
    // constraint (control::free_roll_axes, WbcStructure::free_roll_axis).
    if (roll_axes[f].squaredNorm() > 0.0) {
      const Eigen::Vector3d a = sole.rotation * roll_axes[f];
      std::ostringstream dir;
      dir.precision(2);
      dir << std::fixed << "(" << a.x() << ", " << a.y() << ", " << a.z() << ")";
      std::string joints;
      for (int j : idx.leg_joints[f]) joints += (joints.empty() ? "" : ", ") + m.joint(j).name;
      add("warning", "legs", std::string("the ") + side[f] + " leg (" + joints + ") cannot rotate its sole about the horizontal axis " +
                                 dir.str() + " (world, nominal posture) without moving it (a 5-joint leg without ankle roll or pitch): in "
                                 "single support the pelvis' tilt about that axis is tied to where the leg puts the body; the walking "
                                 "controller leaves that rotation out of the stance foot's constraint (docs/new-robot.md \"Legs without "
                                 "ankle roll\")");
    }
  }
  // Turning: a leg must be able to turn its sole about the vertical relative to the pelvis (a hip
  // yaw joint). Without, the daemon refuses every walk command with a yaw rate and the controller
  // holds the heading (control::turn_authority), whatever walk.max_wz_rad_s says.
  const comand::control::TurnAuthority turn = comand::control::turn_authority(robot);
  if (!turn.can_turn)
    add("warning", "turning", turn.reason + ": the daemon refuses walk commands with a yaw rate (comanctl walk --wz) and walks it straight, "
                              "holding its heading; nothing to configure");
  if (!d.controller_params.empty() && std::filesystem::exists(d.controller_params)) {
    try {
      (void)comand::control::load_controller_params(d.controller_params, comand::control::ControllerConfig{});
    } catch (const std::exception& e) {
      add("error", "controller", e.what());
    }
  }
  const double dz = data.frame_placement(idx.sole_frames[0]).translation.z() - data.frame_placement(idx.sole_frames[1]).translation.z();
  if (std::abs(dz) > 0.002)
    add("warning", "feet", "the soles are " + std::to_string(std::abs(dz) * 1000.0) + " mm apart in height at the nominal posture");
  const double dy = data.frame_placement(idx.sole_frames[0]).translation.y() - data.frame_placement(idx.sole_frames[1]).translation.y();
  if (dy < 0.5 * ((d.soles[0].y_max_m - d.soles[0].y_min_m) + (d.soles[1].y_max_m - d.soles[1].y_min_m)))
    add("error", "feet", "the left sole is not left of the right one by more than a sole width at the nominal posture (" + std::to_string(dy) + " m)");
  // IMU.
  const auto& imu = m.frame(idx.imu_frame);
  if (imu.body != 0)
    add("warning", "imu", "IMU frame '" + d.imu_frame + "' is on '" + m.body_link(imu.body) + "', behind joint '" + m.joint(imu.body - 1).name +
                              "': the estimator places it through the measured joints (its acceleration relative to the base is neglected)");
  if (!d.controller_params.empty() && !std::filesystem::exists(d.controller_params))
    add("error", "controller", "controller parameter file '" + d.controller_params.string() + "' (robot.yaml 'controller') does not exist");

  int errors = 0;
  for (const Finding& f : findings) errors += f.severity == "error" ? 1 : 0;
  if (as_json) {
    json out;
    out["robot"] = d.source.string();
    out["errors"] = errors;
    json list = json::array();
    for (const Finding& f : findings) list.push_back({{"severity", f.severity}, {"what", f.what}, {"message", f.message}});
    out["findings"] = list;
    out["mimic_joints"] = mimic;
    out["turning"] = {{"can_turn", turn.can_turn}, {"per_leg", {turn.per_leg[0], turn.per_leg[1]}}, {"min", comand::control::TurnAuthority::kMinTurnAuthority}};
    std::cout << out.dump(2) << "\n";
  } else {
    std::printf("robot %s: %s, %d joints, %.2f kg, base link %s, IMU on %s\n", d.source.string().c_str(), m.name().c_str(),
                m.num_joints(), m.total_mass(), m.body_link(0).c_str(), m.body_link(imu.body).c_str());
    for (const auto& mj : mimic)
      std::printf("mimic joint: %s = %g * %s + %g (no drive: moved by its leader through the mechanism)\n",
                  mj["joint"].get<std::string>().c_str(), mj["multiplier"].get<double>(), mj["leader"].get<std::string>().c_str(),
                  mj["offset"].get<double>());
    for (const Finding& f : findings) std::printf("%s: %s: %s\n", f.severity.c_str(), f.what.c_str(), f.message.c_str());
    std::printf("%d error(s), %zu warning(s)\n", errors, findings.size() - static_cast<std::size_t>(errors));
  }
  return errors > 0 ? comand::tools::kExitInput : 0;
}

int main(int argc, char** argv) {
  CLI::App app{"coman-model: inspect a robot model (URDF [+ robot.yaml]) and evaluate its rigid-body dynamics"};
  app.require_subcommand(1);
  std::string urdf;
  std::string robot_yaml;
  std::string base_link;

  CLI::App* info = app.add_subcommand("info", "joints, links, masses, total mass, CoM at the nominal posture");
  bool as_json = false;
  info->add_option("urdf", urdf, "URDF file (optional with --robot: overrides its urdf key)");
  info->add_option("--robot", robot_yaml, "robot.yaml: validated against the URDF; gives the nominal posture");
  info->add_option("--base-link", base_link, "floating-base link (default: URDF root; with --robot: its base_link)");
  info->add_flag("--json", as_json, "print JSON instead of text");

  CLI::App* dyn = app.add_subcommand("dynamics", "JSON with M, h, g, CoM, J_com and placements/Jacobians of frames");
  std::vector<double> q_in;
  std::vector<double> v_in;
  std::string state_file;
  std::vector<std::string> frame_names;
  bool normalize = false;
  dyn->add_option("urdf", urdf, "URDF file (optional with --robot)");
  dyn->add_option("--robot", robot_yaml, "robot.yaml (default q: its nominal posture; default frames: soles, feet, IMU)");
  dyn->add_option("--base-link", base_link, "floating-base link (default: URDF root)");
  dyn->add_option("--q", q_in, "nq numbers: x y z qx qy qz qw then joints in model order (default: nominal/neutral)")->delimiter(',');
  dyn->add_option("--v", v_in, "nv numbers: base linear, base angular (base frame), joint rates (default: 0)")->delimiter(',');
  dyn->add_option("--state", state_file, "JSON file {\"q\": [...], \"v\": [...]} (instead of --q/--v)");
  dyn->add_option("--frames", frame_names, "frames to report (URDF link names, comma separated, or 'all')")->delimiter(',');
  dyn->add_flag("--normalize", normalize, "normalise a non-unit base quaternion instead of rejecting it");

  CLI::App* chk = app.add_subcommand("check", "what is missing or suspicious in a robot (inertias, limits, feet, IMU) before running it");
  chk->add_option("robot", robot_yaml, "robot.yaml")->required();
  chk->add_flag("--json", as_json, "print JSON instead of text");

  app.footer("Exit codes: 0 ok, 1 bad input (model, robot.yaml, state or frame; check: errors found), 2 bad command line.");
  comand::tools::init_app(app, "coman-model");
  if (const auto rc = comand::tools::parse(app, "coman-model", argc, argv)) return *rc;
  try {
    if (info->parsed()) return run_info(urdf, robot_yaml, base_link, as_json);
    if (chk->parsed()) return run_check(robot_yaml, as_json);
    if (dyn->parsed()) return run_dynamics(urdf, robot_yaml, base_link, q_in, v_in, state_file, frame_names, normalize);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "coman-model: %s\n", e.what());
    return comand::tools::kExitInput;
  }
  return 0;
}
