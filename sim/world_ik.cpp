// Initial posture: leg inverse kinematics that puts both soles flat on the terrain
// (initial.feet_on_terrain). Configuration time only.
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sim/world_impl.hpp"

namespace comand::sim {

namespace {

// Solves the n x n system a x = b in place (Gauss-Jordan, partial pivoting); false if singular.
bool solve_dense(std::vector<double>& a, std::vector<double>& b, int n) {
  for (int c = 0; c < n; ++c) {
    int piv = c;
    for (int r = c + 1; r < n; ++r)
      if (std::abs(a[static_cast<std::size_t>(r * n + c)]) > std::abs(a[static_cast<std::size_t>(piv * n + c)])) piv = r;
    if (std::abs(a[static_cast<std::size_t>(piv * n + c)]) < 1e-14) return false;
    for (int k = 0; k < n; ++k) std::swap(a[static_cast<std::size_t>(c * n + k)], a[static_cast<std::size_t>(piv * n + k)]);
    std::swap(b[static_cast<std::size_t>(c)], b[static_cast<std::size_t>(piv)]);
    const double d = a[static_cast<std::size_t>(c * n + c)];
    for (int r = 0; r < n; ++r) {
      if (r == c) continue;
      const double f = a[static_cast<std::size_t>(r * n + c)] / d;
      if (f == 0.0) continue;
      for (int k = c; k < n; ++k) a[static_cast<std::size_t>(r * n + k)] -= f * a[static_cast<std::size_t>(c * n + k)];
      b[static_cast<std::size_t>(r)] -= f * b[static_cast<std::size_t>(c)];
    }
  }
  for (int r = 0; r < n; ++r) b[static_cast<std::size_t>(r)] /= a[static_cast<std::size_t>(r * n + r)];
  return true;
}

// Pose error [position; rotation vector] of `target` relative to `current` (world axes).
std::array<double, 6> pose_error(const btTransform& target, const btTransform& current) {
  btQuaternion dq = target.getRotation() * current.getRotation().inverse();
  if (dq.w() < 0.0) dq = btQuaternion(-dq.x(), -dq.y(), -dq.z(), -dq.w());
  const double sin_half = std::sqrt(dq.x() * dq.x() + dq.y() * dq.y() + dq.z() * dq.z());
  const double angle = 2.0 * std::atan2(sin_half, dq.w());
  const double k = sin_half > 1e-12 ? angle / sin_half : 2.0;
  const btVector3 dp = target.getOrigin() - current.getOrigin();
  return {dp.x(), dp.y(), dp.z(), k * dq.x(), k * dq.y(), k * dq.z()};
}

}  // namespace

void World::place_feet_on_terrain(Pose& base_pose, std::vector<double>& q0) {
  Impl& im = *impl_;
  const std::string where = scenario_.source.empty() ? scenario_.name : scenario_.source.string();
  const std::vector<double> zero(joint_count(), 0.0);
  base_pose.translation[2] = 0.0;
  set_state(base_pose, q0, zero);
  struct FootTarget {
    int sole_link = -1;
    std::vector<std::size_t> joints;  // independent simulator joints on the path base -> sole
    btTransform target;
  };
  std::array<FootTarget, 2> feet;
  double base_z = 0.0;
  const std::array<const FootDescription*, 2> descs{&robot_.left_foot, &robot_.right_foot};
  for (std::size_t f = 0; f < 2; ++f) {
    FootTarget& ft = feet[f];
    ft.sole_link = robot_.link_index(descs[f]->sole_frame);
    for (int l = ft.sole_link; l > 0; l = robot_.links[static_cast<std::size_t>(l)].parent) {
      if (!is_movable(robot_.links[static_cast<std::size_t>(l)].joint_kind)) continue;
      for (std::size_t j = 0; j < robot_.joint_link.size(); ++j)
        if (robot_.joint_link[j] == l) ft.joints.push_back(j);
    }
    // A mimic joint on the path (a split knee) moves with its leader: the leader's column of
    // the Jacobian below includes it (apply_mimic after every change), and it is no unknown.
    for (const MimicJoint& m : robot_.mimics) {
      const auto at = std::find(ft.joints.begin(), ft.joints.end(), static_cast<std::size_t>(m.joint));
      if (at == ft.joints.end()) continue;
      ft.joints.erase(at);
    }
    const SoleRectangle& r = robot_.soles[f];
    const btVector3 centre_local(0.5 * (r.x_min_m + r.x_max_m), 0.5 * (r.y_min_m + r.y_max_m), 0.0);
    const double hx = 0.5 * (r.x_max_m - r.x_min_m);
    const double hy = 0.5 * (r.y_max_m - r.y_min_m);
    const btTransform sole = im.link_world(ft.sole_link);
    // The terrain's mean gradient under the sole rectangle (world axes) gives the sole's normal.
    const btVector3 c = sole * centre_local;
    const double gx = (terrain_->height_m(c.x() + hx, c.y()) - terrain_->height_m(c.x() - hx, c.y())) / (2.0 * hx);
    const double gy = (terrain_->height_m(c.x(), c.y() + hy) - terrain_->height_m(c.x(), c.y() - hy)) / (2.0 * hy);
    const btVector3 n = btVector3(-gx, -gy, 1.0).normalized();
    const btVector3 z(0.0, 0.0, 1.0);
    const btVector3 axis = z.cross(n);
    const double s = axis.length();
    btQuaternion tilt = btQuaternion::getIdentity();
    if (s > 1e-12) tilt = btQuaternion(axis / s, std::atan2(s, z.dot(n)));
    btTransform target;
    target.setRotation(tilt * sole.getRotation());
    const btVector3 c_target(c.x(), c.y(), terrain_->height_m(c.x(), c.y()));
    target.setOrigin(c_target - target.getBasis() * centre_local);
    ft.target = target;
    base_z += 0.5 * (c_target.z() - c.z());  // keep the legs' mean nominal height
  }
  base_pose.translation[2] = base_z;
  set_state(base_pose, q0, zero);
  // Damped Gauss-Newton on each leg's joints with a finite-difference Jacobian (configuration
  // time only).
  for (FootTarget& ft : feet) {
    const int n = static_cast<int>(ft.joints.size());
    double err_norm = 0.0;
    for (int it = 0; it < 100; ++it) {
      const std::array<double, 6> e = pose_error(ft.target, im.link_world(ft.sole_link));
      err_norm = 0.0;
      for (double v : e) err_norm = std::max(err_norm, std::abs(v));
      if (err_norm < 1e-10) break;
      std::vector<double> jac(static_cast<std::size_t>(6 * n));
      constexpr double kEps = 1e-7;
      for (int k = 0; k < n; ++k) {
        const std::size_t j = ft.joints[static_cast<std::size_t>(k)];
        const double saved = q0[j];
        q0[j] = saved + kEps;
        robot_.apply_mimic(q0);
        set_state(base_pose, q0, zero);
        const std::array<double, 6> e2 = pose_error(ft.target, im.link_world(ft.sole_link));
        q0[j] = saved;
        robot_.apply_mimic(q0);
        for (int r = 0; r < 6; ++r)
          jac[static_cast<std::size_t>(r * n + k)] = -(e2[static_cast<std::size_t>(r)] - e[static_cast<std::size_t>(r)]) / kEps;
      }
      // dq = Jᵀ (J Jᵀ + λ I)⁻¹ e
      std::vector<double> a(36, 0.0);
      std::vector<double> b(e.begin(), e.end());
      for (int r = 0; r < 6; ++r)
        for (int c = 0; c < 6; ++c) {
          double sum = r == c ? 1e-8 : 0.0;
          for (int k = 0; k < n; ++k) sum += jac[static_cast<std::size_t>(r * n + k)] * jac[static_cast<std::size_t>(c * n + k)];
          a[static_cast<std::size_t>(r * 6 + c)] = sum;
        }
      if (!solve_dense(a, b, 6)) break;
      for (int k = 0; k < n; ++k) {
        double dq = 0.0;
        for (int r = 0; r < 6; ++r) dq += jac[static_cast<std::size_t>(r * n + k)] * b[static_cast<std::size_t>(r)];
        const std::size_t j = ft.joints[static_cast<std::size_t>(k)];
        const LinkDescription& link = robot_.links[static_cast<std::size_t>(robot_.joint_link[j])];
        q0[j] = std::clamp(q0[j] + std::clamp(dq, -0.2, 0.2), link.lower_rad, link.upper_rad);
      }
      robot_.apply_mimic(q0);
      set_state(base_pose, q0, zero);
    }
    if (err_norm > 1e-6) {
      throw std::runtime_error(where + ": initial.feet_on_terrain: the " +
                               (&ft == &feet[0] ? std::string("left") : std::string("right")) +
                               " sole cannot be placed flat on the terrain (pose error " + std::to_string(err_norm) +
                               " after inverse kinematics; terrain too steep for the joint limits?)");
    }
  }
}

}  // namespace comand::sim
