// Sensors: the end-of-period sample (noise, quantisation), delayed readings, ground truth.
#include <algorithm>
#include <cmath>

#include "sim/world_impl.hpp"

namespace comand::sim {

bool World::Impl::sample_sensors(std::uint64_t step, double time_s, const SensorNoise& noise,
                                 double period_s) noexcept {
  Sample& smp = ring[step % ring.size()];
  const SensorNoise& sn = noise;
  smp.step = step;
  smp.time_s = time_s;
  bool finite = true;
  for (std::size_t j = 0; j < joint_body.size(); ++j) {
    const int link = joint_body[j] - 1;
    double q = mb->getJointPos(link);
    double qd = mb->getJointVel(link);
    finite = finite && std::isfinite(q) && std::isfinite(qd);
    if (sn.encoder_noise_std_rad > 0.0) q += sn.encoder_noise_std_rad * rng_encoder.gaussian();
    if (sn.encoder_resolution_rad > 0.0) q = sn.encoder_resolution_rad * std::round(q / sn.encoder_resolution_rad);
    if (sn.velocity_noise_std_rad_s > 0.0) qd += sn.velocity_noise_std_rad_s * rng_velocity.gaussian();
    double tau = tau_cmd[j];
    if (sn.torque_noise_std_nm > 0.0) tau += sn.torque_noise_std_nm * rng_torque.gaussian();
    smp.q[j] = q;
    smp.qd[j] = qd;
    smp.tau[j] = tau;
  }
  const int imu_body = link_body[static_cast<std::size_t>(imu_link)];
  const btTransform imu = link_world(imu_link);
  const btMatrix3x3 Rt = imu.getBasis().transpose();
  const btVector3 v_imu = point_velocity_world(imu_body, imu.getOrigin());
  const btVector3 a_world = (v_imu - imu_velocity_prev) / period_s;
  imu_velocity_prev = v_imu;
  btQuaternion q_imu = imu.getRotation();
  btVector3 gyro = Rt * body_omega_world(imu_body);
  btVector3 acc = Rt * (a_world - world->getGravity());
  if (sn.imu_orientation_noise_std_rad > 0.0) {
    const double s = sn.imu_orientation_noise_std_rad;
    const btVector3 d(s * rng_imu.gaussian(), s * rng_imu.gaussian(), s * rng_imu.gaussian());
    const double a = d.length();
    if (a > 0.0) q_imu = q_imu * btQuaternion(d / a, a);
  }
  if (sn.imu_gyro_noise_std_rad_s > 0.0)
    for (int i = 0; i < 3; ++i) gyro[i] += sn.imu_gyro_noise_std_rad_s * rng_imu.gaussian();
  if (sn.imu_accel_noise_std_m_s2 > 0.0)
    for (int i = 0; i < 3; ++i) acc[i] += sn.imu_accel_noise_std_m_s2 * rng_imu.gaussian();
  smp.imu_q = quat(q_imu.normalized());
  smp.gyro = vec(gyro);
  smp.acc = vec(acc);
  const btVector3 bp = mb->getBasePos();
  finite = finite && std::isfinite(bp.x()) && std::isfinite(bp.y()) && std::isfinite(bp.z());
  return finite;
}


SensorFrame World::make_sensor_frame() const {
  SensorFrame f;
  f.joint_position_rad.assign(joint_count(), 0.0);
  f.joint_velocity_rad_s.assign(joint_count(), 0.0);
  f.joint_torque_nm.assign(joint_count(), 0.0);
  read_sensors(f);
  return f;
}

GroundTruth World::make_ground_truth() const {
  GroundTruth g;
  g.joint_position_rad.assign(joint_count(), 0.0);
  g.joint_velocity_rad_s.assign(joint_count(), 0.0);
  g.joint_torque_nm.assign(joint_count(), 0.0);
  ground_truth(g);
  return g;
}

void World::read_sensors(SensorFrame& out) const noexcept {
  const Impl& im = *impl_;
  const SensorNoise& sn = scenario_.sensors;
  const std::size_t n = im.ring.size();
  auto sample = [&](int delay) -> const Impl::Sample& {
    const std::uint64_t d = static_cast<std::uint64_t>(delay);
    const std::uint64_t s = step_ >= d ? step_ - d : 0;
    return im.ring[s % n];
  };
  const Impl::Sample& enc = sample(sn.encoder_delay_periods);
  const Impl::Sample& vel = sample(sn.velocity_delay_periods);
  const Impl::Sample& tor = sample(sn.torque_delay_periods);
  const Impl::Sample& imu = sample(sn.imu_delay_periods);
  out.step = step_;
  out.time_s = time_s();
  out.joint_count = joint_count();
  out.joint_position_rad = enc.q;
  out.joint_velocity_rad_s = vel.qd;
  out.joint_torque_nm = tor.tau;
  out.imu_orientation = imu.imu_q;
  out.imu_angular_velocity_rad_s = imu.gyro;
  out.imu_linear_acceleration_m_s2 = imu.acc;
}

void World::ground_truth(GroundTruth& out) const noexcept {
  const Impl& im = *impl_;
  out.step = step_;
  out.time_s = time_s();
  const btTransform base = im.link_world(im.base_link) * im.base_frame;
  out.base = pose(base);
  out.base_angular_velocity_rad_s = vec(im.body_omega_world(0));
  out.base_linear_velocity_m_s = vec(im.point_velocity_world(0, base.getOrigin()));
  double m = 0.0;
  btVector3 mc(0, 0, 0), p(0, 0, 0);
  for (std::size_t b = 0; b < im.bodies.size(); ++b) {
    const double mb = im.bodies[b].mass;
    m += mb;
    mc += mb * im.body_com_world(static_cast<int>(b)).getOrigin();
    p += mb * im.body_com_velocity_world(static_cast<int>(b));
  }
  out.mass_kg = m;
  out.com_m = vec(mc / m);
  out.com_velocity_m_s = vec(p / m);
  out.linear_momentum_kg_m_s = vec(p);
  out.joint_count = joint_count();
  // Sized on the first call only (make_ground_truth() sizes them at configuration time).
  out.joint_position_rad.resize(joint_count());
  out.joint_velocity_rad_s.resize(joint_count());
  out.joint_torque_nm.resize(joint_count());
  for (std::size_t j = 0; j < joint_count(); ++j) {
    const int link = im.joint_body[j] - 1;
    out.joint_position_rad[j] = im.mb->getJointPos(link);
    out.joint_velocity_rad_s[j] = im.mb->getJointVel(link);
    out.joint_torque_nm[j] = im.tau_cmd[j];
  }
  const int ls = robot_.link_index(robot_.left_foot.sole_frame);
  const int rs = robot_.link_index(robot_.right_foot.sole_frame);
  out.left_sole = ls >= 0 ? pose(im.link_world(ls)) : Pose{};
  out.right_sole = rs >= 0 ? pose(im.link_world(rs)) : Pose{};
  out.left_foot = im.feet[0];
  out.right_foot = im.feet[1];
  out.other_contact_points = im.other_points;
  out.other_contact_link = im.other_link;
  out.other_contact_force_n = vec(im.other_force);
  out.self_contact_points = im.self_points;
  out.max_penetration_m = im.max_penetration;
  out.torque_saturations = im.saturations;
  out.mimic_error = 0.0;
  for (const MimicJoint& mj : robot_.mimics)
    out.mimic_error = std::max(out.mimic_error, std::abs(im.mb->getJointPos(im.joint_body[static_cast<std::size_t>(mj.joint)] - 1) -
                                                         mj.multiplier * im.mb->getJointPos(im.joint_body[static_cast<std::size_t>(mj.leader)] - 1) -
                                                         mj.offset));
}

}  // namespace comand::sim
