#pragma once
// Contact estimation from the joint torques and the model (issue "Robust walking", item 1).
//
// A generalized-momentum observer (De Luca et al.) estimates the external generalized force
// τ_ext acting on the robot from what the controller knows: the mass matrix M(q), the nonlinear
// effects h(q, v) = C(q, v) v + g(q), the estimated velocity v and the torques the controller
// commanded. With p = M v the equation of motion M v̇ + h = Sᵀτ + τ_ext gives
//   ṗ = Sᵀτ − h + Ṁ v + τ_ext,
// and the residual r = K_O (p − p̂), p̂̇ = Sᵀτ − h + Ṁ v + r, obeys ṙ = K_O (τ_ext − r): a
// first-order low-pass of τ_ext with bandwidth K_O, without joint accelerations. Ṁ v is taken
// as (M_k − M_{k−1}) v_k / dt. The external generalized force is then split into the two foot
// wrenches (world axes, at the sole centre) by a damped least-squares fit of
// τ_ext = J_Lᵀ w_L + J_Rᵀ w_R over all nv rows: the base rows give the total wrench, each leg's
// joint rows its own foot's share.
//
// From the wrenches: the force along each sole's normal, a touchdown decision with hysteresis
// (a normal force above touchdown_force_n for touchdown_cycles cycles, released below
// liftoff_fraction × touchdown_force_n), and the centre of pressure in the sole frame (for leg odometry anchored at the
// contact point). reset() and update() are real-time safe (sized at construction).

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "control/model.hpp"

namespace comand::control {

struct ContactEstimatorParams {
  double observer_gain = 60.0;       // K_O, 1/s (bandwidth of the force estimate)
  double touchdown_force_n = 60.0;   // normal force above which a foot is in contact, N
  double liftoff_fraction = 0.4;     // and below this fraction of it, it is not any more
  int touchdown_cycles = 3;          // consecutive cycles above touchdown_force_n
  double wrench_damping = 1e-6;      // Tikhonov damping of the wrench fit (relative)
};

void validate(const ContactEstimatorParams& params);

class ContactEstimator {
 public:
  using Matrix6X = Eigen::Matrix<double, 6, Eigen::Dynamic>;
  using Vector6 = Eigen::Matrix<double, 6, 1>;

  // nv: the model's velocity dimension; joint_v_index: the v index of every actuated joint in
  // model joint order (6 + j). Throws std::invalid_argument on invalid parameters.
  ContactEstimator(int nv, const ContactEstimatorParams& params);

  // Starts the observer from the current state (residual zero). Real-time safe.
  void reset(const Eigen::MatrixXd& mass_matrix, const Eigen::VectorXd& v) noexcept;

  // One cycle: M, h and v of this cycle, the joint torques applied since the previous cycle
  // (num_joints = nv − 6), the foot Jacobians at the sole centres (world-aligned, 6 x nv, linear
  // rows first), the sole rotations (world) and the sole-centre offsets in the sole frames.
  void update(const Eigen::MatrixXd& mass_matrix, const Eigen::VectorXd& nonlinear_effects,
              const Eigen::VectorXd& v, const Eigen::VectorXd& joint_torque,
              const std::array<const Matrix6X*, 2>& foot_jacobian,
              const std::array<Eigen::Matrix3d, 2>& sole_rotation, double dt_s) noexcept;

  void set_params(const ContactEstimatorParams& params);
  [[nodiscard]] const ContactEstimatorParams& params() const noexcept { return params_; }
  // The model's mimic joints (q_m = k q_l + b): their mechanism's torque (μ on the mimic row,
  // −k μ on the leader's) is part of the residual but no foot wrench; the wrench fit then works
  // in the independent coordinates (residual and Jacobian column of each mimic joint folded onto
  // its leader's, k times, which removes μ). Configuration time (allocates).
  void set_mimic_joints(const Model& model);

  // Estimated external wrench on each foot [force; moment], world axes, at the sole centre.
  [[nodiscard]] const Vector6& wrench(int foot) const noexcept {
    return wrench_[static_cast<std::size_t>(foot)];
  }
  // Force along the sole normal (positive pushing the foot up), N.
  [[nodiscard]] double normal_force(int foot) const noexcept {
    return normal_force_[static_cast<std::size_t>(foot)];
  }
  // Touchdown decision with hysteresis.
  [[nodiscard]] bool in_contact(int foot) const noexcept {
    return contact_[static_cast<std::size_t>(foot)];
  }
  // Centre of pressure relative to the sole centre, sole frame (x, y); zero when unloaded.
  [[nodiscard]] const Eigen::Vector2d& cop(int foot) const noexcept {
    return cop_[static_cast<std::size_t>(foot)];
  }
  [[nodiscard]] const Eigen::VectorXd& residual() const noexcept { return residual_; }
  [[nodiscard]] bool ready() const noexcept { return ready_; }

 private:
  ContactEstimatorParams params_;
  int nv_ = 0;
  Eigen::MatrixXd m_prev_;
  Eigen::VectorXd p_hat_;
  Eigen::VectorXd residual_;
  Eigen::VectorXd scratch_;
  struct Mimic {
    int v;         // v index of the mimic joint
    int leader_v;  // v index of its leader
    double multiplier;
  };
  std::vector<Mimic> mimic_;
  std::array<Matrix6X, 2> jac_fold_{};  // foot Jacobians with the mimic columns folded
  std::array<Vector6, 2> wrench_{};
  std::array<double, 2> normal_force_{0.0, 0.0};
  std::array<bool, 2> contact_{true, true};
  std::array<int, 2> above_{0, 0};
  std::array<Eigen::Vector2d, 2> cop_{Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  bool ready_ = false;
};

}  // namespace comand::control
