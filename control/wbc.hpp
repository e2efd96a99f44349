#pragma once
// Layer 1: whole-body QP controller (paper section II, Eq. 1-2), in its reduced form.
//
// The upper-body joints are not QP variables: they follow a posture PD at the acceleration level
// (q̈_u known before the solve, its M_·u q̈_u term moved into the QP's constants), and their
// torques come after the solve from the full model. The QP keeps
//   x = [ q̈_r (base 6 + leg joints) | λ (6 per foot in contact, world axes, at the sole centre) | σ
//   (3) ].
// Leg torques are not variables: the leg rows of the equation of motion give them as an affine
// function of x, τ_L = M_Lr q̈_r + h_L − J_Lᵀ λ, which enters the torque cost and the torque limits.
// Equalities: the six unactuated base rows of the EoM; q̈_m = k q̈_l for a leg's mimic joints; stance feet J q̈ + J̇q̇ = −k_d v (no slip, a
// little damping against drift; less the rotation a 5-joint leg cannot make, free_roll_axis); soft CoM dynamics
// Σ f_i − σ = m (p̈_com,des − g) (g the gravity vector, i.e. + g e_z for gravity −g e_z).
// Inequalities per contact, in the foot frame: f_z ≥ f_min, friction pyramid |f_x|,|f_y| ≤ μ f_z,
// CoP inside that foot's sole rectangle, |m_z| ≤ μ_rot f_z; leg torque limits.
// The swing-foot task J q̈ + J̇q̇ = ẍ_des is a heavily weighted cost rather than the paper's hard
// equality: a swing demand that the torque limits cannot meet then degrades the swing tracking
// instead of making the whole QP infeasible (docs/wbc.md).
// Costs: ‖q̈ − q̈_d‖ (q̈_d zero except the base angular acceleration from layer 2), ‖τ‖, ‖λ‖
// (per foot, lower for the foot nearer the CoM in double support), ‖σ‖ with σ ≫ base orientation.
// update() is real-time safe: no allocation, returns a status.

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "control/dynamics.hpp"
#include "control/model.hpp"
#include "control/qp/qp_problem.hpp"
#include "control/qp/qp_solver.hpp"

namespace comand::control {

inline constexpr int kNumFeet = 2;

// Structure of the controlled robot, by model indices (see RobotDescription for the names).
struct WbcStructure {
  std::vector<int> leg_joints;    // model joint indices (0-based, v index 6 + j), both legs
  std::vector<int> upper_joints;  // held fixed
  std::array<int, kNumFeet> sole_frame{-1, -1};  // model frame ids of the sole frames (left, right)
  // Per foot [left, right]: centre of its contact rectangle in its sole frame and the half lengths
  // (x, y) of the rectangle, m (robot.yaml may give the feet different rectangles).
  std::array<Eigen::Vector2d, kNumFeet> sole_center{Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(0.0, 0.0)};
  std::array<Eigen::Vector2d, kNumFeet> sole_half_size{Eigen::Vector2d(0.1, 0.05), Eigen::Vector2d(0.1, 0.05)};
  // Per foot: the horizontal axis (sole frame, unit) about which the leg cannot rotate its sole
  // without moving it (a 5-joint leg without ankle roll: the rotational part of the left null
  // space of the leg's Jacobian at the nominal posture), zero for a leg of 6 independent joints.
  // Non-zero: the stance foot's no-slip equality leaves out the rotation about that axis (its row
  // keeps only its slack; with w_stance_slack 0 the foot stays a full 6-D equality): the QP does
  // not demand of the leg a rotation it cannot make. The CoP rectangle stays (docs/new-robot.md
  // "Legs without ankle roll").
  std::array<Eigen::Vector3d, kNumFeet> free_roll_axis{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  // Control period h, s: the joint damping a torque held for one period can cancel (WbcParams
  // joint_damping_fraction).
  double period_s = 0.001;
};

struct WbcParams {
  double friction_mu = 0.6;         // linearised friction pyramid coefficient (keep < true μ)
  double yaw_friction_mu = 0.02;    // μ_rot: |m_z| ≤ μ_rot f_z, m
  double min_normal_force_n = 5.0;  // f_z ≥ this on every contact foot
  double cop_margin_m = 0.005;      // CoP kept this far inside the sole rectangle
  double torque_limit_scale = 1.0;  // fraction of the URDF effort limits used
  double stance_damping = 70.0;     // k_d of the stance-foot no-slip constraint, 1/s (docs/walking.md)
  // Diagonal cost weights (½ w x²).
  double w_qdd = 1e-4;             // joint and base-linear accelerations
  double w_base_angular = 10.0;    // base angular acceleration tracking
  double w_torque = 1e-3;          // leg torques
  double w_force = 1e-5;           // contact wrench (scaled per foot by its support weight)
  double w_moment = 1e-3;          // contact moments (ankle torques: weak ankles)
  double w_sigma = 1e3;            // CoM dynamics slack
  // Slack on the stance-foot no-slip equality (6 per contact foot, m/s² and rad/s²): keeps the QP
  // feasible when the torque, friction and CoP limits cannot hold the feet still (then the feet
  // are asked to accelerate as little as possible instead of the solve failing). 0: hard
  // equality (the QP can be infeasible).
  double w_stance_slack = 1e5;
  // Cap on active-set changes per solve (a bounded worst case per control cycle). A capped solve
  // is a failed cycle (kQpFailed), counted by the supervisor's QP-failure streak. Over 400 QPs of
  // a recorded walk the most any solve needed was 4 (docs/qp.md).
  int qp_max_iterations = 50;
  double w_swing = 10.0;           // swing-foot linear acceleration tracking
  double w_swing_rotation = 10.0;  // swing-foot angular acceleration tracking
  // Upper-body posture. The joints follow q̈_u = upper_acc_kp (q_ref − q) − upper_acc_kd q̇,
  // realised through the full model (inertia-scaled, so every joint gets the same bandwidth
  // whatever its inertia, and the QP accounts for the arms' motion in the base and leg rows),
  // plus an optional joint-level PD on top (N m/rad, N m s/rad). A joint-level PD stiff enough
  // for the heavy waist makes the light arm joints oscillate under sensor delay.
  double upper_kp = 0.0;
  double upper_kd = 0.0;
  // 100 / 20: through the CAN HAL the upper-body drives run at 250 Hz (rate_divider 4, stale
  // samples and torques held 4 ms); 400 / 40 walked without the HAL but made the QP infeasible
  // within two steps through it (docs/daemon.md). Both paths pass every walking scenario at 100/20.
  double upper_acc_kp = 100.0;  // 1/s²
  double upper_acc_kd = 20.0;   // 1/s
  // Joint damping b and Coulomb friction f of the URDF (<dynamics damping friction>, what the
  // simulator applies and a real joint has): the equation of motion the QP and the torque output
  // use is M q̈ + h + τ_p = S τ + Jᵀ λ with the passive torque
  //   τ_p = damping_fraction · b_h q̇ + friction_fraction · f · tanh(q̇ / friction_velocity)
  // per joint, so the commanded torque carries it and the leg torque limits hold for the sum.
  // b_h = b / (1 + h b / I) with I the joint's own body's inertia about its axis and h the
  // control period: the damping one period can take out of that body's motion (implicit Euler,
  // as the simulator integrates it). Cancelling more (b itself when h b approaches I, e.g.
  // 3 N m s/rad on a light forearm) is positive velocity feedback the sampled loop cannot hold.
  // q̇ is the state the QP acts on (the estimate, predicted over delay_compensation_s).
  // 0 / 0 (the default): the controller ignores the joint friction. On (1 / 1) it tracks the
  // command closer on flat ground and under delay, but falls in blind-terrain scenarios that
  // walk without it (docs/new-robot.md "Joint damping and friction").
  double joint_damping_fraction = 0.0;
  double joint_friction_fraction = 0.0;
  double friction_velocity_rad_s = 0.05;  // rad/s (m/s): |q̇| where tanh reaches 0.76 of f
  // Upper-body joints whose drive keeps the torque of its last slot this cycle (commanded at a
  // divided rate, between its slots; WbcHeldTorques): true: their torque is fixed to the held one
  // in the QP's equation of motion and their accelerations follow from it (substituted, the QP
  // keeps its size), so the legs and contacts are planned around the torques the upper body
  // really applies. false: they get the posture PD and the torque computed after the solve.
  bool fix_held_torques = false;
};

// Validates bounds; throws std::invalid_argument naming the parameter and its value.
void validate(const WbcParams& params);

// Per model joint (both num_joints, or both empty: every joint commanded): commanded[j] 0 when the
// torque computed this cycle does not reach joint j's drive this cycle, which keeps acting with
// torque_nm[j] (N m). Used with WbcParams::fix_held_torques for upper-body joints (a mimic joint
// follows its leader's entry); leg joints are always QP variables.
struct WbcHeldTorques {
  std::span<const std::uint8_t> commanded;
  std::span<const double> torque_nm;
};

struct WbcTask {
  Eigen::Vector3d com_acc = Eigen::Vector3d::Zero();           // world
  Eigen::Vector3d base_angular_acc = Eigen::Vector3d::Zero();  // world
  std::array<Eigen::Matrix<double, 6, 1>, kNumFeet>
      foot_acc{};  // sole centre [linear; angular], world
  std::array<bool, kNumFeet> contact{true, true};
  std::array<double, kNumFeet> support_weight{0.5, 0.5};
};

enum class WbcStatus : std::uint8_t {
  kOk,
  kNoContact,      // neither foot in contact: the QP has no support to act through
  kDynamicsError,  // q or v rejected by the dynamics (size, quaternion)
  kQpFailed,       // the solver did not return an optimal solution (see qp_status())
};

[[nodiscard]] const char* to_string(WbcStatus status) noexcept;

class WholeBodyController {
 public:
  // Throws std::invalid_argument on an inconsistent structure or invalid parameters.
  WholeBodyController(const Model& model, const WbcStructure& structure, const WbcParams& params);

  // One cycle at the estimated state (q, v): prepare() then solve(). upper_posture holds the
  // reference angles of structure.upper_joints (same order). On kOk, torque() holds all joint
  // torques (model joint order). Real-time safe.
  [[nodiscard]] WbcStatus update(const Eigen::Ref<const Eigen::VectorXd>& q,
                                 const Eigen::Ref<const Eigen::VectorXd>& v, const WbcTask& task,
                                 std::span<const double> upper_posture) noexcept;
  // The two halves of update(), so the layers above can read the kinematics (CoM, feet) of this
  // cycle's state before they set the task: prepare() updates the model terms and the foot
  // kinematics; solve() builds and solves the QP at the prepared state.
  [[nodiscard]] WbcStatus prepare(const Eigen::Ref<const Eigen::VectorXd>& q,
                                  const Eigen::Ref<const Eigen::VectorXd>& v) noexcept;
  [[nodiscard]] WbcStatus solve(const WbcTask& task, std::span<const double> upper_posture) noexcept {
    return solve(task, upper_posture, WbcHeldTorques{});
  }
  // With the torques the drives hold this cycle (WbcParams::fix_held_torques): on kOk the torque()
  // of a held upper-body joint equals its held torque and joint_acceleration() holds the
  // accelerations that torque gives. Real-time safe.
  [[nodiscard]] WbcStatus solve(const WbcTask& task, std::span<const double> upper_posture,
                                const WbcHeldTorques& held) noexcept;

  // Takes new parameters (validated, throws). Call between cycles.
  void set_params(const WbcParams& params);
  [[nodiscard]] const WbcParams& params() const noexcept { return params_; }

  [[nodiscard]] const Eigen::VectorXd& torque() const noexcept { return torque_; }
  // Solution of the last successful update.
  [[nodiscard]] const Eigen::VectorXd& joint_acceleration() const noexcept { return qdd_; }  // nv
  [[nodiscard]] const Eigen::Matrix<double, 6, 1>& contact_wrench(int foot) const noexcept {
    return wrench_[static_cast<std::size_t>(
        foot)];  // world axes, at the sole centre; zero if swing
  }
  [[nodiscard]] const Eigen::Vector3d& com_slack() const noexcept { return sigma_; }
  [[nodiscard]] qp::QpStatus qp_status() const noexcept { return solver_.info().status; }
  [[nodiscard]] const qp::QpInfo& qp_info() const noexcept { return solver_.info(); }
  // The QP of the last solve() (its actual size), e.g. to record it (coman-scenario --dump-qp).
  [[nodiscard]] const qp::QpProblem& last_problem() const noexcept { return problem_; }
  [[nodiscard]] const Data& data() const noexcept { return data_; }
  [[nodiscard]] const Model& model() const noexcept { return model_; }
  [[nodiscard]] int reduced_dofs() const noexcept { return nr_; }
  // Upper-body joints (mimic joints not counted) whose torque the last solve() fixed to the held one.
  [[nodiscard]] int held_joints() const noexcept { return n_held_; }
  // Effort limit used for each model joint (N m).
  [[nodiscard]] const Eigen::VectorXd& torque_limit() const noexcept { return torque_limit_; }
  // Passive joint torque τ_p (damping and friction, see WbcParams) the last prepare() computed,
  // per model joint, N m: part of torque().
  [[nodiscard]] const Eigen::VectorXd& passive_torque() const noexcept { return passive_; }
  // b_h of each model joint (WbcParams), N m s/rad.
  [[nodiscard]] const Eigen::VectorXd& sampled_damping() const noexcept { return damping_h_; }
  // τ_p at joint velocities v (nv, the joint rows used) with the current parameters, into out
  // (num_joints). Real-time safe.
  void passive_torque(const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::Ref<Eigen::VectorXd> out) const noexcept;
  // Sole-centre pose and velocity from the last update (world), for the layers above.
  [[nodiscard]] const Se3& foot_pose(int foot) const noexcept {
    return foot_pose_[static_cast<std::size_t>(foot)];
  }
  // Sole-centre Jacobian (world-aligned, linear rows first, 6 x nv) from the last prepare().
  [[nodiscard]] const Matrix6X& foot_jacobian(int foot) const noexcept {
    return jac_[static_cast<std::size_t>(foot)];
  }
  [[nodiscard]] const Vector6& foot_velocity(int foot) const noexcept {
    return foot_velocity_[static_cast<std::size_t>(foot)];
  }

 private:
  void foot_terms(int foot) noexcept;
  void build_qp(const WbcTask& task) noexcept;
  // Held upper-body torques: the accelerations of the held joints as a0 − Y x_r (x_r the reduced
  // accelerations) and their terms in the base and leg rows; false (nothing held) when none is
  // held or the held joints' inertia is not positive definite. Real-time safe.
  bool prepare_held(const WbcHeldTorques& held) noexcept;

  const Model& model_;
  WbcStructure structure_;
  WbcParams params_;
  Data data_;
  int nv_ = 0;
  int nr_ = 0;                      // reduced dofs: 6 + legs
  std::vector<int> reduced_index_;  // v index of each reduced dof
  std::vector<int> upper_v_index_;
  // Mimic joints among the upper body (Model JointInfo::mimic_leader): positions in upper_v_index_
  // of the mimic joint and of its leader, and the multiplier. Their acceleration is k times the
  // leader's, their torque (the mechanism's) is carried by the leader's actuator.
  struct UpperMimic {
    std::size_t joint;
    std::size_t leader;
    double multiplier;
  };
  std::vector<UpperMimic> upper_mimic_;
  // Mimic joints inside the legs (a split knee, a linkage ankle): positions in leg_joints of the
  // mimic joint and of its leader (a leg joint too). The QP keeps both accelerations as variables
  // with the equality q̈_m = k q̈_l; the mimic joint's EoM row is the mechanism's torque, folded
  // onto the leader's row by virtual work (τ_l + k τ_m: the leader's limit and the cost act on
  // it), no command of its own; the mimic joint's own effort limit (if the URDF gives one) bounds
  // the torque the linkage transmits.
  struct LegMimic {
    int joint;
    int leader;
    double multiplier;
  };
  std::vector<LegMimic> leg_mimic_;
  std::vector<std::uint8_t> upper_is_mimic_;  // per upper_v_index_ entry
  // Held upper-body torques (fix_held_torques), per upper group g: an independent upper joint
  // (upper_group_[g], its position in upper_v_index_) with the mimic joints that follow it, e_g its
  // direction in v (1 at the leader, k at each mimic). Sized in the constructor.
  std::vector<std::size_t> upper_group_;
  std::vector<int> upper_group_of_;        // per upper_v_index_ entry: its group
  std::vector<double> upper_group_weight_;  // per upper_v_index_ entry: its e_g (1 or the multiplier)
  std::vector<std::uint8_t> held_;         // per group: held this cycle
  Eigen::MatrixXd held_mhr_;               // groups x nr: e_gᵀ M (reduced columns), zero if free
  Eigen::MatrixXd held_inertia_;           // groups x groups: e_gᵀ M e_g' (identity where free)
  Eigen::LLT<Eigen::MatrixXd> held_llt_;
  Eigen::MatrixXd held_y_;                 // groups x nr: Y = G⁻¹ M_hr
  Eigen::VectorXd held_a0_;                // groups: held accelerations at x_r = 0
  Eigen::MatrixXd held_w_;                 // nr x nr: −M_hrᵀ Y, added to the base and leg rows
  Eigen::VectorXd held_w0_;                // nr: M_hrᵀ a0
  int n_held_ = 0;
  Eigen::VectorXd torque_limit_;  // per model joint
  Eigen::VectorXd passive_;       // per model joint: τ_p at the prepared state
  Eigen::VectorXd damping_h_;     // per model joint: b_h, N m s/rad (before the fraction)
  // Per-foot kinematics at the sole centre (world-aligned).
  std::array<Matrix6X, kNumFeet> jac_{};
  std::array<Vector6, kNumFeet> jdot_qdot_{};
  std::array<Se3, kNumFeet> foot_pose_{};
  std::array<Vector6, kNumFeet> foot_velocity_{};
  // QP.
  qp::QpProblem problem_;
  qp::QpSolver solver_;
  qp::QpSettings settings_;
  Eigen::MatrixXd torque_map_;  // legs x n: τ_L = T x + t0
  Eigen::VectorXd torque_offset_;
  // Results.
  Eigen::VectorXd torque_;
  Eigen::VectorXd qdd_;
  Eigen::VectorXd qdd_upper_;  // nv, upper-body posture accelerations (zero elsewhere)
  std::array<Eigen::Matrix<double, 6, 1>, kNumFeet> wrench_{};
  Eigen::Vector3d sigma_ = Eigen::Vector3d::Zero();
  std::array<int, kNumFeet> wrench_offset_{-1, -1};
  // State of the last prepare().
  Eigen::VectorXd q_;
  Eigen::VectorXd v_;
  bool prepared_ = false;
  int sigma_offset_ = 0;
  int stance_slack_offset_ = -1;  // first stance slack variable, -1 when hard
  Vector6 max_stance_slack_ = Vector6::Zero();

 public:
  // Largest stance-foot slack of the last solve (0 with a hard constraint or when unused).
  [[nodiscard]] double stance_slack() const noexcept { return max_stance_slack_.cwiseAbs().maxCoeff(); }
};

}  // namespace comand::control
