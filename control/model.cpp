#include "control/model.hpp"

#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>

namespace comand::control {

const char* to_string(JointType type) noexcept {
  switch (type) {
    case JointType::revolute: return "revolute";
    case JointType::continuous: return "continuous";
    case JointType::prismatic: return "prismatic";
  }
  return "unknown";
}

namespace {

// Collects urdfdom's console_bridge messages during one parse so errors can be reported with the
// source name instead of being printed to stderr. Loading is not real-time; a mutex serialises it.
class CapturingHandler final : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char* /*filename*/,
           int /*line*/) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN) {
      if (!messages_.empty()) messages_ += "; ";
      messages_ += text;
    }
  }
  [[nodiscard]] const std::string& messages() const noexcept { return messages_; }

 private:
  std::string messages_;
};

std::mutex& parse_mutex() {
  static std::mutex m;
  return m;
}

Se3 to_se3(const urdf::Pose& pose) {
  Se3 m;
  const Eigen::Quaterniond quat(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z);
  m.rotation = quat.normalized().toRotationMatrix();
  m.translation = Vector3(pose.position.x, pose.position.y, pose.position.z);
  return m;
}

std::string fmt(double x) {
  std::ostringstream s;
  s.precision(10);
  s << x;
  return s.str();
}

// Mass, centre of mass and rotational inertia about the CoM, accumulated in one body frame.
struct MassAccumulator {
  double mass = 0.0;
  Vector3 first_moment = Vector3::Zero();  // sum m c
  Matrix3 second = Matrix3::Zero();        // sum (I_c + m (|c|^2 1 - c c^T)) about the body origin

  void add(double m, const Vector3& c, const Matrix3& inertia_com) {
    mass += m;
    first_moment += m * c;
    second += inertia_com + m * (c.squaredNorm() * Matrix3::Identity() - c * c.transpose());
  }
  [[nodiscard]] Vector3 com() const { return mass > 0.0 ? Vector3(first_moment / mass) : Vector3::Zero(); }
  [[nodiscard]] Matrix3 inertia_about_com() const {
    const Vector3 c = com();
    return second - mass * (c.squaredNorm() * Matrix3::Identity() - c * c.transpose());
  }
};

}  // namespace

class ModelBuilder {
 public:
  ModelBuilder(const urdf::ModelInterface& urdf, std::string source, const ModelOptions& options)
      : urdf_(urdf), source_(std::move(source)), options_(options) {}

  Model build() {
    model_.name_ = urdf_.getName();
    model_.source_ = source_;
    model_.gravity_ = options_.gravity;
    const urdf::LinkConstSharedPtr root = urdf_.getRoot();
    if (!root) throw std::runtime_error(source_ + ": URDF has no root link");
    model_.root_link_ = root->name;
    add_body(-1, Se3::identity(), Vector6::Zero(), false, root->name);
    visit(*root, 0, Se3::identity());
    add_extra_frames();
    resolve_mimic();
    if (!options_.base_link.empty() || options_.base_rotation != Matrix3::Identity())
      reroot_base(options_.base_link.empty() ? root->name : options_.base_link, options_.base_rotation);
    finish();
    return std::move(model_);
  }

 private:
  int add_body(int parent, const Se3& tree, const Vector6& subspace, bool prismatic, const std::string& link) {
    model_.parent_.push_back(parent);
    model_.tree_.push_back(tree);
    model_.subspace_.push_back(subspace);
    model_.prismatic_.push_back(prismatic ? 1 : 0);
    model_.body_link_.push_back(link);
    acc_.emplace_back();
    return static_cast<int>(model_.parent_.size()) - 1;
  }

  void add_link_inertia(const urdf::Link& link, int body, const Se3& link_in_body) {
    if (!link.inertial) return;
    const urdf::Inertial& in = *link.inertial;
    const std::string where = source_ + ": link '" + link.name + "' <inertial>";
    if (!std::isfinite(in.mass) || in.mass < 0.0)
      throw std::runtime_error(where + " mass " + fmt(in.mass) + ": expected a finite mass >= 0 kg");
    Matrix3 inertia;
    inertia << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
    if (!inertia.allFinite()) throw std::runtime_error(where + ": inertia has non-finite entries");
    const Eigen::SelfAdjointEigenSolver<Matrix3> eig(inertia);
    const Vector3 ev = eig.eigenvalues();
    const double scale = std::max(1.0, ev.cwiseAbs().maxCoeff());
    if (ev.minCoeff() < -1e-12 * scale)
      throw std::runtime_error(where + ": inertia is not positive semi-definite (smallest eigenvalue " +
                               fmt(ev.minCoeff()) + " kg m^2); expected a physical inertia tensor");
    if (ev(0) + ev(1) < ev(2) * (1.0 - 1e-9))
      model_.warnings_.push_back(where + ": principal moments " + fmt(ev(0)) + ", " + fmt(ev(1)) + ", " +
                                 fmt(ev(2)) + " violate the triangle inequality (not a physical rigid body); used as given");
    const Se3 inertial_in_body = link_in_body * to_se3(in.origin);
    const Matrix3& r = inertial_in_body.rotation;
    acc_[static_cast<std::size_t>(body)].add(in.mass, inertial_in_body.translation, r * inertia * r.transpose());
  }

  void add_frame(const std::string& name, int body, const Se3& placement) {
    model_.frames_.push_back(FrameInfo{name, body, placement});
  }

  void visit(const urdf::Link& link, int body, const Se3& link_in_body) {
    add_frame(link.name, body, link_in_body);
    add_link_inertia(link, body, link_in_body);
    for (const urdf::JointSharedPtr& joint_ptr : link.child_joints) {
      const urdf::Joint& joint = *joint_ptr;
      const urdf::LinkConstSharedPtr child = urdf_.getLink(joint.child_link_name);
      if (!child) throw std::runtime_error(source_ + ": joint '" + joint.name + "' child link '" + joint.child_link_name + "' not found");
      const Se3 joint_in_body = link_in_body * to_se3(joint.parent_to_joint_origin_transform);
      const std::string where = source_ + ": joint '" + joint.name + "'";
      if (joint.mimic && joint.type == urdf::Joint::FIXED)
        throw std::runtime_error(where + " is fixed and mimics '" + joint.mimic->joint_name +
                                 "': expected a revolute, continuous or prismatic mimic joint");
      switch (joint.type) {
        case urdf::Joint::FIXED:
          visit(*child, body, joint_in_body);
          break;
        case urdf::Joint::REVOLUTE:
        case urdf::Joint::CONTINUOUS:
        case urdf::Joint::PRISMATIC: {
          Vector3 axis(joint.axis.x, joint.axis.y, joint.axis.z);
          const double norm = axis.norm();
          if (!(norm > 1e-9) || !std::isfinite(norm))
            throw std::runtime_error(where + " axis (" + fmt(axis.x()) + " " + fmt(axis.y()) + " " + fmt(axis.z()) +
                                     "): expected a non-zero axis");
          axis /= norm;
          const bool prismatic = joint.type == urdf::Joint::PRISMATIC;
          Vector6 s = Vector6::Zero();
          if (prismatic) s.head<3>() = axis; else s.tail<3>() = axis;
          JointInfo info;
          info.name = joint.name;
          info.parent_link = joint.parent_link_name;
          info.child_link = joint.child_link_name;
          if (joint.type == urdf::Joint::CONTINUOUS) {
            info.type = JointType::continuous;
            info.lower = -std::numeric_limits<double>::infinity();
            info.upper = std::numeric_limits<double>::infinity();
          } else {
            info.type = prismatic ? JointType::prismatic : JointType::revolute;
            if (!joint.limits)
              throw std::runtime_error(where + " (" + (prismatic ? "prismatic" : "revolute") +
                                       "): missing <limit>; expected lower/upper limits (URDF requires them)");
            info.lower = joint.limits->lower;
            info.upper = joint.limits->upper;
            if (!(info.lower <= info.upper))
              throw std::runtime_error(where + " <limit> lower " + fmt(info.lower) + " > upper " + fmt(info.upper) +
                                       ": expected lower <= upper");
          }
          if (joint.limits) {
            info.velocity_limit = joint.limits->velocity;
            info.effort_limit = joint.limits->effort;
          }
          if (joint.dynamics) {
            info.damping = joint.dynamics->damping;
            info.friction = joint.dynamics->friction;
            if (!(info.damping >= 0.0) || !(info.friction >= 0.0))
              throw std::runtime_error(where + " <dynamics> damping " + fmt(info.damping) + ", friction " +
                                       fmt(info.friction) + ": expected values >= 0");
          }
          if (joint.mimic) {
            const urdf::JointMimic& mimic = *joint.mimic;
            if (!std::isfinite(mimic.multiplier) || !std::isfinite(mimic.offset) || mimic.multiplier == 0.0)
              throw std::runtime_error(where + " <mimic joint='" + mimic.joint_name + "' multiplier='" +
                                       fmt(mimic.multiplier) + "' offset='" + fmt(mimic.offset) +
                                       "'>: expected a finite, non-zero multiplier and a finite offset "
                                       "(a multiplier of 0 is a fixed joint)");
            mimic_.push_back({static_cast<int>(model_.joints_.size()), mimic.joint_name, mimic.multiplier, mimic.offset});
          }
          model_.joints_.push_back(info);
          const int child_body = add_body(body, joint_in_body, s, prismatic, child->name);
          visit(*child, child_body, Se3::identity());
          break;
        }
        case urdf::Joint::FLOATING:
        case urdf::Joint::PLANAR:
          throw std::runtime_error(where + " has type " +
                                   (joint.type == urdf::Joint::FLOATING ? "floating" : "planar") +
                                   ": unsupported inside the tree; expected revolute, continuous, prismatic or fixed "
                                   "(the floating base is added by the model itself)");
        default:
          throw std::runtime_error(where + " has an unknown type; expected revolute, continuous, prismatic or fixed");
      }
    }
  }

  // Every mimic joint onto its independent leader: chains composed (q_a = k1 q_b + b1 with
  // q_b = k2 q_c + b2 gives q_a = k1 k2 q_c + k1 b2 + b1); a missing or fixed leader and a
  // cycle are errors naming the joints.
  void resolve_mimic() {
    std::vector<int> raw(model_.joints_.size(), -1);  // index into mimic_ per joint
    for (std::size_t i = 0; i < mimic_.size(); ++i) raw[static_cast<std::size_t>(mimic_[i].joint)] = static_cast<int>(i);
    auto leader_of = [&](const RawMimic& m) {
      const std::string where = source_ + ": joint '" + model_.joints_[static_cast<std::size_t>(m.joint)].name + "'";
      for (std::size_t j = 0; j < model_.joints_.size(); ++j)
        if (model_.joints_[j].name == m.leader) return static_cast<int>(j);
      const urdf::JointConstSharedPtr other = urdf_.getJoint(m.leader);
      if (other)
        throw std::runtime_error(where + " mimics '" + m.leader +
                                 "', which is not a movable joint (fixed or floating); expected a revolute, "
                                 "continuous or prismatic joint to follow");
      throw std::runtime_error(where + " mimics '" + m.leader + "': no joint of that name in the URDF");
    };
    for (const RawMimic& m : mimic_) {
      double k = 1.0;
      double b = 0.0;
      int j = m.joint;
      std::vector<int> chain;
      while (raw[static_cast<std::size_t>(j)] >= 0) {
        const RawMimic& step = mimic_[static_cast<std::size_t>(raw[static_cast<std::size_t>(j)])];
        chain.push_back(j);
        b += k * step.offset;
        k *= step.multiplier;
        j = leader_of(step);
        if (std::find(chain.begin(), chain.end(), j) != chain.end()) {
          std::string names;
          for (int c : chain) names += "'" + model_.joints_[static_cast<std::size_t>(c)].name + "' -> ";
          throw std::runtime_error(source_ + ": joint '" + model_.joints_[static_cast<std::size_t>(m.joint)].name +
                                   "': mimic cycle " + names + "'" + model_.joints_[static_cast<std::size_t>(j)].name +
                                   "'; expected every chain of mimic joints to end at an independent joint");
        }
      }
      JointInfo& info = model_.joints_[static_cast<std::size_t>(m.joint)];
      info.mimic_leader = j;
      info.mimic_multiplier = k;
      info.mimic_offset = b;
      model_.mimic_joints_.push_back(m.joint);
    }
    std::sort(model_.mimic_joints_.begin(), model_.mimic_joints_.end());
  }

  void add_extra_frames() {
    for (const ExtraFrame& e : options_.extra_frames) {
      const FrameInfo* parent = nullptr;
      for (const FrameInfo& f : model_.frames_)
        if (f.name == e.parent_link) parent = &f;
      if (parent == nullptr)
        throw std::runtime_error(source_ + ": frame '" + e.name + "': parent link '" + e.parent_link + "' is not a link of the URDF");
      const FrameInfo frame{e.name, parent->body, parent->placement * e.placement};
      model_.frames_.push_back(frame);
    }
  }

  // Re-express body 0 in the frame of `base_link` (which must be rigidly attached to the root),
  // turned by `rotation` (the base frame's axes in the link's axes).
  void reroot_base(const std::string& base_link, const Matrix3& rotation) {
    const FrameInfo* base = nullptr;
    for (const FrameInfo& f : model_.frames_)
      if (f.name == base_link) base = &f;
    if (base == nullptr)
      throw std::runtime_error(source_ + ": base link '" + base_link + "' is not a link of the URDF");
    if (base->body != 0)
      throw std::runtime_error(source_ + ": base link '" + base_link + "' is connected to the root link '" +
                               model_.root_link_ + "' through movable joints; expected the URDF root or a link fixed to it");
    Se3 base_frame = base->placement;
    base_frame.rotation = base_frame.rotation * rotation;
    const Se3 body_from_base = base_frame.inverse();  // old body-0 frame -> base frame
    for (FrameInfo& f : model_.frames_)
      if (f.body == 0) f.placement = body_from_base * f.placement;
    for (std::size_t i = 1; i < model_.parent_.size(); ++i)
      if (model_.parent_[i] == 0) model_.tree_[i] = body_from_base * model_.tree_[i];
    MassAccumulator& a = acc_[0];
    MassAccumulator moved;
    if (a.mass > 0.0 || a.second.squaredNorm() > 0.0) {
      const Matrix3& r = body_from_base.rotation;
      moved.add(a.mass, body_from_base.act(a.com()), r * a.inertia_about_com() * r.transpose());
    }
    a = moved;
    model_.body_link_[0] = base_link;
  }

  void finish() {
    const std::size_t nb = model_.parent_.size();
    model_.inertia_.resize(nb);
    model_.rigid_inertia_.resize(nb);
    model_.mass_.resize(nb);
    model_.com_.resize(nb);
    for (std::size_t i = 0; i < nb; ++i) apply_inertia_floor(i);
    for (std::size_t i = 0; i < nb; ++i) {
      model_.mass_[i] = acc_[i].mass;
      model_.com_[i] = acc_[i].com();
      model_.inertia_[i] = spatial_inertia(acc_[i].mass, acc_[i].com(), acc_[i].inertia_about_com());
      model_.rigid_inertia_[i] = RigidInertia::from_matrix(model_.inertia_[i]);
      // Exactly symmetric (the 6x6 assembly may differ in the last bit), so crba's M is too.
      Matrix3& rot = model_.rigid_inertia_[i].rotational;
      rot = (0.5 * (rot + rot.transpose())).eval();
    }
    // A movable subtree without any mass or inertia leaves its joint's acceleration undetermined
    // (M singular): reject it instead of producing a singular mass matrix.
    std::vector<double> subtree(nb, 0.0);
    for (std::size_t i = nb; i-- > 0;) {
      subtree[i] += model_.mass_[i] + model_.inertia_[i].bottomRightCorner<3, 3>().trace();
      if (i > 0) subtree[static_cast<std::size_t>(model_.parent_[i])] += subtree[i];
    }
    for (std::size_t i = 1; i < nb; ++i)
      if (!(subtree[i] > 0.0))
        throw std::runtime_error(source_ + ": joint '" + model_.joints_[i - 1].name + "' moves link '" +
                                 model_.body_link_[i] + "' and a subtree with zero mass and zero inertia: the mass matrix "
                                 "would be singular; expected an <inertial> with mass > 0 or a fixed joint");
    double total = 0.0;
    for (double m : model_.mass_) total += m;
    model_.total_mass_ = total;
    if (!(total > 0.0)) throw std::runtime_error(source_ + ": total mass is zero; expected links with <inertial> mass");
    model_.joint_kind_.assign(nb, JointKind::revolute);
    model_.tree_rotation_identity_.assign(nb, 0);
    for (std::size_t i = 0; i < nb; ++i)
      model_.tree_rotation_identity_[i] = model_.tree_[i].rotation == Matrix3::Identity() ? 1 : 0;
    for (std::size_t i = 1; i < nb; ++i) {
      const Vector6& s = model_.subspace_[i];
      if (model_.prismatic_[i] != 0) {
        model_.joint_kind_[i] = JointKind::prismatic;
        continue;
      }
      for (int k = 0; k < 3; ++k)
        if (s.tail<3>() == Vector3::Unit(k)) model_.joint_kind_[i] = static_cast<JointKind>(k);
    }
    model_.frame_is_body_.clear();
    for (const FrameInfo& f : model_.frames_) {
      const bool identity = f.placement.rotation == Matrix3::Identity() && f.placement.translation == Vector3::Zero();
      model_.frame_is_body_.push_back(identity ? 1 : 0);
    }
    for (std::size_t i = 0; i < model_.frames_.size(); ++i)
      for (std::size_t k = 0; k < i; ++k)
        if (model_.frames_[i].name == model_.frames_[k].name)
          throw std::runtime_error(source_ + ": duplicate link name '" + model_.frames_[i].name + "'");
  }

  // Principal moments below 0.4 m r_min^2 are raised to it (zero inertias make the simulator
  // diverge; the model and the simulator use the same floor).
  void apply_inertia_floor(std::size_t body) {
    MassAccumulator& a = acc_[body];
    if (!(a.mass > 0.0)) return;
    const double floor = 0.4 * a.mass * kMinInertiaRadius_m * kMinInertiaRadius_m;
    const Matrix3 inertia = a.inertia_about_com();
    const Eigen::SelfAdjointEigenSolver<Matrix3> eig(inertia);
    const Vector3 ev = eig.eigenvalues();
    if (ev.minCoeff() >= floor) return;
    const Vector3 raised = ev.cwiseMax(floor);
    const Matrix3 fixed = eig.eigenvectors() * raised.asDiagonal() * eig.eigenvectors().transpose();
    a.second += fixed - inertia;
    model_.warnings_.push_back(source_ + ": link '" + model_.body_link_[body] + "' (with its fixed children): principal moment " +
                               fmt(ev.minCoeff()) + " kg m^2 raised to " + fmt(floor) +
                               " (a solid sphere of radius " + fmt(kMinInertiaRadius_m) + " m); zero inertia is not simulable");
  }

  const urdf::ModelInterface& urdf_;
  std::string source_;
  const ModelOptions& options_;
  Model model_;
  std::vector<MassAccumulator> acc_;
  struct RawMimic {
    int joint;           // model joint index of the mimic joint
    std::string leader;  // <mimic joint=...> as written
    double multiplier;
    double offset;
  };
  std::vector<RawMimic> mimic_;
};

Model Model::from_urdf_string(const std::string& xml, const std::string& source_name, const ModelOptions& options) {
  urdf::ModelInterfaceSharedPtr urdf;
  std::string messages;
  {
    const std::lock_guard<std::mutex> lock(parse_mutex());
    CapturingHandler handler;
    console_bridge::useOutputHandler(&handler);
    try {
      urdf = urdf::parseURDF(xml);
    } catch (...) {
      console_bridge::restorePreviousOutputHandler();
      throw;
    }
    console_bridge::restorePreviousOutputHandler();
    messages = handler.messages();
  }
  if (!urdf)
    throw std::runtime_error(source_name + ": not a valid URDF" + (messages.empty() ? std::string() : ": " + messages));
  ModelBuilder builder(*urdf, source_name, options);
  return builder.build();
}

Model Model::from_urdf_file(const std::filesystem::path& path, const ModelOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path.string() + ": cannot open URDF file");
  std::ostringstream text;
  text << in.rdbuf();
  return from_urdf_string(text.str(), path.string(), options);
}

std::optional<int> Model::find_joint(std::string_view name) const noexcept {
  for (std::size_t j = 0; j < joints_.size(); ++j)
    if (joints_[j].name == name) return static_cast<int>(j);
  return std::nullopt;
}

std::optional<int> Model::find_frame(std::string_view name) const noexcept {
  for (std::size_t f = 0; f < frames_.size(); ++f)
    if (frames_[f].name == name) return static_cast<int>(f);
  return std::nullopt;
}

int Model::joint_id(std::string_view name) const {
  if (const auto j = find_joint(name)) return *j;
  throw std::out_of_range("model '" + name_ + "' (" + source_ + "): no joint named '" + std::string(name) + "'");
}

int Model::frame_id(std::string_view name) const {
  if (const auto f = find_frame(name)) return *f;
  throw std::out_of_range("model '" + name_ + "' (" + source_ + "): no frame (link) named '" + std::string(name) + "'");
}

void Model::apply_mimic(Eigen::Ref<Eigen::VectorXd> joint_q, Eigen::Ref<Eigen::VectorXd> joint_v) const noexcept {
  for (const int m : mimic_joints_) {
    const JointInfo& info = joints_[static_cast<std::size_t>(m)];
    joint_q(m) = info.mimic_multiplier * joint_q(info.mimic_leader) + info.mimic_offset;
    joint_v(m) = info.mimic_multiplier * joint_v(info.mimic_leader);
  }
}

Eigen::VectorXd Model::neutral_configuration() const {
  Eigen::VectorXd q(nq());
  q << Vector3::Zero(), Eigen::Vector4d(0.0, 0.0, 0.0, 1.0), Eigen::VectorXd::Zero(num_joints());  // quaternion x y z w
  for (int j = 0; j < num_joints(); ++j) {
    const JointInfo& info = joints_[static_cast<std::size_t>(j)];
    q.coeffRef(7 + j) = std::clamp(0.0, info.lower, info.upper);
  }
  for (const int m : mimic_joints_) {
    const JointInfo& info = joints_[static_cast<std::size_t>(m)];
    q.coeffRef(7 + m) = info.mimic_multiplier * q(7 + info.mimic_leader) + info.mimic_offset;
  }
  return q;
}

Data::Data(const Model& model) {
  const auto nb = static_cast<std::size_t>(model.num_bodies());
  const auto nf = static_cast<std::size_t>(model.num_frames());
  const int nv = model.nv();
  l_m_i_.resize(nb);
  o_m_i_.resize(nb);
  o_m_f_.resize(nf);
  v_.assign(nb, Vector6::Zero());
  a_bias_.assign(nb, Vector6::Zero());
  v_rnea_.assign(nb, Vector6::Zero());
  a_.assign(nb, Vector6::Zero());
  f_.assign(nb, Vector6::Zero());
  y_crb_.assign(nb, RigidInertia{});
  o_s_.assign(nb, Vector6::Zero());
  subtree_mass_.assign(nb, 0.0);
  subtree_mass_com_.assign(nb, Vector3::Zero());
  mass_matrix_ = Eigen::MatrixXd::Zero(nv, nv);
  tau_ = Eigen::VectorXd::Zero(nv);
  nle_ = Eigen::VectorXd::Zero(nv);
  gravity_ = Eigen::VectorXd::Zero(nv);
  zero_v_ = Eigen::VectorXd::Zero(nv);
  com_jacobian_ = Matrix3X::Zero(3, nv);
}

}  // namespace comand::control
