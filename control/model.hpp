#pragma once
// Rigid-body model of a floating-base robot built from URDF (Model, immutable) and the workspace
// its algorithms write into (Data, sized once). Conventions are in docs/model.md:
//   q = [base position in world (3), base quaternion x y z w (4), joint positions (n)], nq = 7 + n
//   v = [base linear velocity, base angular velocity (both in the base frame), joint rates], nv = 6+n
//   joints are numbered depth-first from the root, siblings in urdfdom order (sorted by joint name).
// Body 0 is the floating base; body i >= 1 is moved by joint i - 1 (q index 7 + i - 1, v index
// 6 + i - 1). Fixed joints are merged into their parent body; every URDF link stays a named frame.

#include "control/spatial.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace comand::control {

enum class JointType : std::uint8_t { revolute, continuous, prismatic };

[[nodiscard]] const char* to_string(JointType type) noexcept;

// A named frame rigidly attached to a body (one per URDF link).
struct FrameInfo {
  std::string name;
  int body = 0;              // body the frame moves with
  Se3 placement;             // frame pose in the body frame
};

struct JointInfo {
  std::string name;
  JointType type = JointType::revolute;
  std::string parent_link;   // URDF link the joint hangs from
  std::string child_link;    // URDF link it moves
  double lower = 0.0;        // rad or m; -inf for continuous
  double upper = 0.0;        // rad or m; +inf for continuous
  double velocity_limit = 0.0;  // rad/s or m/s, 0 if the URDF gives none
  double effort_limit = 0.0;    // N m or N, 0 if the URDF gives none
  double damping = 0.0;         // URDF <dynamics damping>, N m s/rad (N s/m); the simulator applies it
  double friction = 0.0;        // URDF <dynamics friction> (Coulomb), N m (N)
  // URDF <mimic joint= multiplier= offset=>: a dependent coordinate, q = mimic_multiplier *
  // q[mimic_leader] + mimic_offset (a chain of mimic joints is composed onto its independent
  // joint). It has no actuator: the mechanism (gear, linkage) moves it; the controller prescribes
  // its acceleration from the leader's and maps its torque onto the leader. -1: independent.
  int mimic_leader = -1;
  double mimic_multiplier = 1.0;
  double mimic_offset = 0.0;
  [[nodiscard]] bool is_mimic() const noexcept { return mimic_leader >= 0; }
};

// A frame that is not a URDF link: rigidly attached to `parent_link` at `placement`.
struct ExtraFrame {
  std::string name;
  std::string parent_link;
  Se3 placement;
};

struct ModelOptions {
  // Link whose frame is the floating-base frame. Empty: the URDF root link. It must be the root or
  // rigidly (fixed joints only) attached to it.
  std::string base_link;
  Vector3 gravity = Vector3(0.0, 0.0, -9.81);  // m/s^2, world frame
  // Orientation of the floating-base frame relative to the base link's frame (identity: the
  // link's own axes). load_robot sets it so the base frame is aligned with the soles at the
  // nominal posture (a pelvis frame pointing backward, say). The base link stays a named frame.
  Matrix3 base_rotation = Matrix3::Identity();
  std::vector<ExtraFrame> extra_frames;  // e.g. sole frames given as offsets from a foot link
};

// Lowest principal moment of a body with mass m: that of a solid sphere of this radius
// (0.4 m r^2). Smaller ones (zero inertias in a URDF) are raised to it with a warning; the
// simulator applies the same floor (sim/robot_description.hpp).
inline constexpr double kMinInertiaRadius_m = 0.005;

// Joint of a body, for the kinematics kernels: a revolute joint about a coordinate axis of the body
// frame (+x, +y or +z exactly, the usual URDF case) has a closed-form rotation and subspace.
enum class JointKind : std::uint8_t { revolute_x, revolute_y, revolute_z, revolute, prismatic };

class Model {
 public:
  // Load a URDF file or string. Throws std::runtime_error naming the source, element and problem
  // for unsupported or invalid content (floating/planar joints, mimic joints whose leader is
  // missing, fixed or part of a mimic cycle, multiple roots, negative masses, massless movable
  // subtrees, zero joint axes). Geometry (meshes) is ignored.
  [[nodiscard]] static Model from_urdf_file(const std::filesystem::path& path, const ModelOptions& options = {});
  [[nodiscard]] static Model from_urdf_string(const std::string& xml, const std::string& source_name,
                                              const ModelOptions& options = {});

  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  [[nodiscard]] const std::string& source() const noexcept { return source_; }
  [[nodiscard]] int nq() const noexcept { return 7 + num_joints(); }
  [[nodiscard]] int nv() const noexcept { return 6 + num_joints(); }
  [[nodiscard]] int num_joints() const noexcept { return static_cast<int>(joints_.size()); }
  [[nodiscard]] int num_bodies() const noexcept { return static_cast<int>(parent_.size()); }
  [[nodiscard]] int num_frames() const noexcept { return static_cast<int>(frames_.size()); }

  [[nodiscard]] const JointInfo& joint(int j) const { return joints_.at(static_cast<std::size_t>(j)); }
  [[nodiscard]] const FrameInfo& frame(int f) const { return frames_.at(static_cast<std::size_t>(f)); }
  // True when frame f coincides with its body's frame (identity placement).
  [[nodiscard]] bool frame_is_body_frame(int f) const noexcept { return frame_is_body_[static_cast<std::size_t>(f)] != 0; }
  [[nodiscard]] const std::vector<JointInfo>& joints() const noexcept { return joints_; }
  [[nodiscard]] const std::vector<FrameInfo>& frames() const noexcept { return frames_; }
  // Joint index 0..n-1 (q index 7 + j, v index 6 + j) or nullopt.
  [[nodiscard]] std::optional<int> find_joint(std::string_view name) const noexcept;
  [[nodiscard]] std::optional<int> find_frame(std::string_view name) const noexcept;
  // Joints that mimic another (JointInfo::is_mimic), in joint order; empty for most robots.
  [[nodiscard]] const std::vector<int>& mimic_joints() const noexcept { return mimic_joints_; }
  // Sets the mimic joints of joint-space vectors (size num_joints(): positions, rates) from their
  // leaders: q_m = k q_l + b, v_m = k v_l. Real-time safe; sizes are the caller's duty.
  void apply_mimic(Eigen::Ref<Eigen::VectorXd> joint_q, Eigen::Ref<Eigen::VectorXd> joint_v) const noexcept;
  // As find_*, but throw std::out_of_range naming the model and the unknown name.
  [[nodiscard]] int joint_id(std::string_view name) const;
  [[nodiscard]] int frame_id(std::string_view name) const;

  // Per body (0 = floating base).
  [[nodiscard]] int parent(int body) const noexcept { return parent_[static_cast<std::size_t>(body)]; }
  // Pose of the joint frame of body i >= 1 in its parent body frame (joint at zero).
  [[nodiscard]] const Se3& tree_placement(int body) const noexcept { return tree_[static_cast<std::size_t>(body)]; }
  // Motion subspace of the joint of body i >= 1 in the body frame ([0; axis] revolute, [axis; 0] prismatic).
  [[nodiscard]] const Vector6& subspace(int body) const noexcept { return subspace_[static_cast<std::size_t>(body)]; }
  [[nodiscard]] bool is_prismatic(int body) const noexcept { return prismatic_[static_cast<std::size_t>(body)] != 0; }
  // Kind of the joint of body i >= 1 (consistent with subspace() and is_prismatic()).
  [[nodiscard]] JointKind joint_kind(int body) const noexcept { return joint_kind_[static_cast<std::size_t>(body)]; }
  // True when tree_placement(body).rotation is exactly the identity.
  [[nodiscard]] bool tree_rotation_is_identity(int body) const noexcept {
    return tree_rotation_identity_[static_cast<std::size_t>(body)] != 0;
  }
  [[nodiscard]] const Matrix6& inertia(int body) const noexcept { return inertia_[static_cast<std::size_t>(body)]; }
  // The same spatial inertia in compact form (mass, first moment, rotational inertia about the origin).
  [[nodiscard]] const RigidInertia& rigid_inertia(int body) const noexcept {
    return rigid_inertia_[static_cast<std::size_t>(body)];
  }
  [[nodiscard]] double body_mass(int body) const noexcept { return mass_[static_cast<std::size_t>(body)]; }
  [[nodiscard]] const Vector3& body_com(int body) const noexcept { return com_[static_cast<std::size_t>(body)]; }
  // URDF link whose frame is the body frame.
  [[nodiscard]] const std::string& body_link(int body) const noexcept { return body_link_[static_cast<std::size_t>(body)]; }

  [[nodiscard]] double total_mass() const noexcept { return total_mass_; }
  [[nodiscard]] const Vector3& gravity() const noexcept { return gravity_; }
  [[nodiscard]] const std::string& root_link() const noexcept { return root_link_; }
  // Non-fatal findings while loading (e.g. inertia violating the triangle inequality).
  [[nodiscard]] const std::vector<std::string>& warnings() const noexcept { return warnings_; }

  // q with the base at the origin, identity orientation, joints at zero (clamped into limits).
  [[nodiscard]] Eigen::VectorXd neutral_configuration() const;

 private:
  friend class ModelBuilder;
  Model() = default;

  std::string name_;
  std::string source_;
  std::string root_link_;
  std::vector<JointInfo> joints_;
  std::vector<int> mimic_joints_;
  std::vector<FrameInfo> frames_;
  std::vector<std::uint8_t> frame_is_body_;
  std::vector<int> parent_;
  std::vector<Se3> tree_;
  std::vector<Vector6, Eigen::aligned_allocator<Vector6>> subspace_;
  std::vector<std::uint8_t> prismatic_;
  std::vector<JointKind> joint_kind_;
  std::vector<std::uint8_t> tree_rotation_identity_;
  std::vector<Matrix6, Eigen::aligned_allocator<Matrix6>> inertia_;
  std::vector<RigidInertia> rigid_inertia_;
  std::vector<double> mass_;
  std::vector<Vector3> com_;
  std::vector<std::string> body_link_;
  double total_mass_ = 0.0;
  Vector3 gravity_ = Vector3(0.0, 0.0, -9.81);
  std::vector<std::string> warnings_;
};

// Workspace of the algorithms in control/dynamics.hpp, every buffer sized in the constructor.
// Results are read through the accessors after the algorithm that computes them has run.
class Data {
 public:
  explicit Data(const Model& model);

  // World pose of each body / frame (forward_kinematics).
  [[nodiscard]] const Se3& body_placement(int body) const noexcept { return o_m_i_[static_cast<std::size_t>(body)]; }
  [[nodiscard]] const Se3& frame_placement(int frame) const noexcept { return o_m_f_[static_cast<std::size_t>(frame)]; }
  // Body spatial velocity in the body frame (forward_kinematics with v).
  [[nodiscard]] const Vector6& body_velocity(int body) const noexcept { return v_[static_cast<std::size_t>(body)]; }
  // Mass matrix nv x nv, full symmetric (crba).
  [[nodiscard]] const Eigen::MatrixXd& mass_matrix() const noexcept { return mass_matrix_; }
  // Generalized forces: rnea result, h(q, v) = C v + g, g(q).
  [[nodiscard]] const Eigen::VectorXd& tau() const noexcept { return tau_; }
  [[nodiscard]] const Eigen::VectorXd& nonlinear_effects() const noexcept { return nle_; }
  [[nodiscard]] const Eigen::VectorXd& generalized_gravity() const noexcept { return gravity_; }
  // Centre of mass (world, m), its velocity (world, m/s) and Jacobian (3 x nv, world axes).
  [[nodiscard]] const Vector3& com() const noexcept { return com_; }
  [[nodiscard]] const Vector3& com_velocity() const noexcept { return com_velocity_; }
  [[nodiscard]] const Matrix3X& com_jacobian() const noexcept { return com_jacobian_; }
  // [linear momentum; angular momentum about the CoM], world axes (centroidal_momentum).
  [[nodiscard]] const Vector6& centroidal_momentum() const noexcept { return centroidal_momentum_; }
  // True after forward_kinematics with velocities (velocity-dependent quantities are valid).
  [[nodiscard]] bool has_velocity() const noexcept { return has_velocity_; }

 private:
  friend struct DataAccess;

 public:
  using Se3Vector = std::vector<Se3>;
  using Vector6Vector = std::vector<Vector6, Eigen::aligned_allocator<Vector6>>;

 private:

  Se3Vector l_m_i_;   // body pose in its parent body
  Se3Vector o_m_i_;   // body pose in world
  Se3Vector o_m_f_;   // frame pose in world
  Vector6Vector v_;   // body velocity, body frame
  Vector6Vector a_bias_;  // body acceleration at zero joint/base acceleration, no gravity
  Vector6Vector v_rnea_;  // rnea body velocity (kept apart from v_ so rnea leaves kinematics intact)
  Vector6Vector a_;   // rnea body acceleration (gravity included)
  Vector6Vector f_;   // rnea body force / crba joint force Y_i S_i (world axes, base origin)
  std::vector<RigidInertia> y_crb_;  // crba: composite inertia of each subtree, body frame
  Vector6Vector o_s_;  // crba: joint motion subspace of each body, world axes, at the base origin
  std::vector<double> subtree_mass_;
  std::vector<Vector3> subtree_mass_com_;  // sum of m * com (world) over the subtree
  Eigen::MatrixXd mass_matrix_;
  Eigen::VectorXd tau_;
  Eigen::VectorXd nle_;
  Eigen::VectorXd gravity_;
  Eigen::VectorXd zero_v_;
  Vector3 com_ = Vector3::Zero();
  Vector3 com_velocity_ = Vector3::Zero();
  Matrix3X com_jacobian_;
  Vector6 centroidal_momentum_ = Vector6::Zero();
  bool has_velocity_ = false;
};

}  // namespace comand::control
