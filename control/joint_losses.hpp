#pragma once
// Joint losses the URDF declares (<dynamics damping friction>) and their compensation: the
// torque a joint loses to viscous damping and Coulomb friction f sign(q̇) (smoothed over
// kFrictionSmoothing_rad_s), added to the whole-body torques so the rigid-body model the QP uses
// sees the torque it asked for. Damping at a sampling period h acts as b' = b / (1 + h b / I)
// (implicit Euler; I = the moving body's own inertia about the joint axis, a lower bound of what
// the joint drives): a damping the period cannot resolve (h b ≫ I, e.g. 3 N m s/rad on a light
// wrist) is neither applied explicitly by the simulator nor compensated explicitly here, which
// would be unstable. The simulator applies the same rule (sim/world_model.cpp). Built at
// configuration time; loss() and add_compensation() are real-time safe (noexcept, no allocation).

#include <span>
#include <vector>

#include "control/model.hpp"

namespace comand::control {

// Coulomb friction is linear below this joint speed (a smooth sign), rad/s.
inline constexpr double kFrictionSmoothing_rad_s = 0.05;

class JointLosses {
 public:
  JointLosses(const Model& model, double period_s);

  // True when some joint has damping or friction.
  [[nodiscard]] bool any() const noexcept { return any_; }
  // Loss torque of joint j at rate qd (N m): b' qd + f clamp(qd / v_s, -1, 1).
  [[nodiscard]] double loss(int j, double qd) const noexcept;
  // tau[j] += loss(j, qd[j]) for every joint (sizes must be num_joints; otherwise nothing).
  void add_compensation(std::span<const double> qd, std::span<double> tau) const noexcept;

 private:
  std::vector<double> damping_;  // b' per joint
  std::vector<double> friction_;
  bool any_ = false;
};

}  // namespace comand::control
