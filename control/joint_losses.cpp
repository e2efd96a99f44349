#include "control/joint_losses.hpp"

#include <algorithm>

namespace comand::control {

JointLosses::JointLosses(const Model& model, double period_s) {
  for (int k = 0; k < model.num_joints(); ++k) {
    const JointInfo& j = model.joint(k);
    const int body = k + 1;
    // The moving body's own inertia about the joint axis through the joint origin (its frame).
    const double inertia = model.is_prismatic(body)
                               ? model.body_mass(body)
                               : double(model.subspace(body).tail<3>().dot(model.rigid_inertia(body).rotational *
                                                                          model.subspace(body).tail<3>()));
    damping_.push_back(inertia > 0.0 ? j.damping / (1.0 + period_s * j.damping / inertia) : 0.0);
    friction_.push_back(j.friction);
    any_ = any_ || j.damping > 0.0 || j.friction > 0.0;
  }
}

double JointLosses::loss(int j, double qd) const noexcept {
  const auto k = static_cast<std::size_t>(j);
  return damping_[k] * qd + friction_[k] * std::clamp(qd / kFrictionSmoothing_rad_s, -1.0, 1.0);
}

void JointLosses::add_compensation(std::span<const double> qd, std::span<double> tau) const noexcept {
  if (qd.size() != damping_.size() || tau.size() != damping_.size()) return;
  for (std::size_t k = 0; k < tau.size(); ++k) tau[k] += loss(static_cast<int>(k), qd[k]);
}

}  // namespace comand::control
