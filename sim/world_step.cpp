// Stepping: held torques (effort clipping, torque delay), one control period of physics with
// joint damping/friction, limits switched near their bounds, pushes, friction changes, contacts.
#include <algorithm>
#include <cmath>

#include "sim/world_impl.hpp"

namespace comand::sim {

SimStatus World::set_joint_torques(std::span<const double> torque_nm) noexcept {
  Impl& im = *impl_;
  if (torque_nm.size() != joint_count()) return SimStatus::bad_input;
  for (double t : torque_nm)
    if (!std::isfinite(t)) return SimStatus::bad_input;
  for (std::size_t j = 0; j < torque_nm.size(); ++j) {
    const double lim = im.effort[j];
    const double t = std::clamp(torque_nm[j], -lim, lim);
    if (t != torque_nm[j]) ++im.saturations;
    im.tau_latest[j] = t;
    if (im.torque_delay == 0) im.tau_cmd[j] = t;
  }
  return SimStatus::ok;
}

void World::Impl::collect_contacts(bool last) noexcept {
  if (last) {
    feet[0] = feet[1] = FootContact{};
    other_points = 0;
    self_points = 0;
    other_link = -1;
    other_force = btVector3(0, 0, 0);
    max_penetration = 0.0;
  }
  const int nm = dispatcher->getNumManifolds();
  for (int m = 0; m < nm; ++m) {
    const btPersistentManifold* pm = dispatcher->getManifoldByIndexInternal(m);
    const auto* ca = btMultiBodyLinkCollider::upcast(pm->getBody0());
    const auto* cb = btMultiBodyLinkCollider::upcast(pm->getBody1());
    if (ca != nullptr && cb != nullptr) {  // robot-robot (self-collision)
      if (last)
        for (int p = 0; p < pm->getNumContacts(); ++p)
          if (pm->getContactPoint(p).getDistance() <= 0.0) ++self_points;
      continue;
    }
    if (ca == nullptr && cb == nullptr) continue;
    const bool robot_is_a = ca != nullptr;
    const int body = (robot_is_a ? ca->m_link : cb->m_link) + 1;
    for (int p = 0; p < pm->getNumContacts(); ++p) {
      const btManifoldPoint& pt = pm->getContactPoint(p);
      if (pt.getDistance() > 1e-4 && pt.m_appliedImpulse <= 0.0) continue;
      btVector3 impulse = pt.m_normalWorldOnB * pt.m_appliedImpulse +
                          pt.m_lateralFrictionDir1 * pt.m_appliedImpulseLateral1 +
                          pt.m_lateralFrictionDir2 * pt.m_appliedImpulseLateral2;
      btVector3 normal = pt.m_normalWorldOnB;
      if (!robot_is_a) {
        impulse = -impulse;
        normal = -normal;
      }
      const btVector3 force = impulse / h;
      const int foot = body == left_body ? 0 : (body == right_body ? 1 : -1);
      if (foot >= 0) foot_force_sum[foot] += force;
      if (!last) continue;
      const double pen = std::max(0.0, -pt.getDistance());
      max_penetration = std::max(max_penetration, pen);
      if (foot >= 0) {
        FootContact& fc = feet[foot];
        if (fc.point_count < kMaxFootContactPoints) {
          ContactPoint& cp = fc.points[fc.point_count++];
          cp.position_m = vec(robot_is_a ? pt.getPositionWorldOnB() : pt.getPositionWorldOnA());
          cp.normal = vec(normal);
          cp.force_n = vec(force);
          cp.penetration_m = pen;
        }
      } else {
        if (other_points == 0) other_link = bodies[static_cast<std::size_t>(body)].link;
        ++other_points;
        other_force += force;
      }
    }
  }
}

SimStatus World::step() noexcept {
  Impl& im = *impl_;
  const std::size_t nj = joint_count();
  im.foot_force_sum[0] = im.foot_force_sum[1] = btVector3(0, 0, 0);
  if (im.torque_delay > 0) {
    const std::size_t n = im.tau_ring.size();
    std::copy(im.tau_latest.begin(), im.tau_latest.end(), im.tau_ring[step_ % n].begin());
    const auto d = static_cast<std::uint64_t>(im.torque_delay);
    if (step_ >= d) std::copy(im.tau_ring[(step_ - d) % n].begin(), im.tau_ring[(step_ - d) % n].end(), im.tau_cmd.begin());
    else std::fill(im.tau_cmd.begin(), im.tau_cmd.end(), 0.0);  // nothing commanded yet reaches the joints
  }
  for (int s = 0; s < im.substeps; ++s) {
    while (im.next_friction < im.friction_changes.size() &&
           im.friction_changes[im.next_friction].at <= im.physics_step) {
      set_friction(im.friction_changes[im.next_friction].mu);
      ++im.next_friction;
    }
    im.mb->clearForcesAndTorques();
    for (std::size_t j = 0; j < nj; ++j) {
      const int link = im.joint_body[j] - 1;
      const double qd = im.mb->getJointVel(link);
      const double q = im.mb->getJointPos(link);
      im.qd_before[j] = qd;
      // Viscous damping plus Coulomb friction smoothed over kFrictionVelocity (explicit, stable).
      const double fric = im.friction[j] * std::clamp(qd / kFrictionVelocity_rad_s, -1.0, 1.0);
      im.mb->addJointTorque(link, im.tau_cmd[j] - im.damping[j] * qd - fric);
      if (!im.limits[j]) continue;  // continuous joint
      const double margin = 0.01 + 4.0 * std::abs(qd) * im.h;
      const bool near = q < im.lower[j] + margin || q > im.upper[j] - margin;
      if (near && im.limit_active[j] == 0) {
        im.world->addMultiBodyConstraint(im.limits[j].get());
        im.limit_active[j] = 1;
      } else if (!near && im.limit_active[j] != 0) {
        im.world->removeMultiBodyConstraint(im.limits[j].get());
        im.limit_active[j] = 0;
      }
    }
    for (const Impl::ScheduledPush& p : im.pushes) {
      if (im.physics_step < p.first || im.physics_step >= p.end) continue;
      const btTransform com = im.body_com_world(p.body);
      const btVector3 r = im.body_link_world(p.body) * p.offset - com.getOrigin();
      if (p.body == 0) {
        im.mb->addBaseForce(p.force);
        im.mb->addBaseTorque(r.cross(p.force));
      } else {
        im.mb->addLinkForce(p.body - 1, p.force);
        im.mb->addLinkTorque(p.body - 1, r.cross(p.force));
      }
    }
    im.world->stepSimulation(im.h, 0, im.h);
    ++im.physics_step;
    for (std::size_t j = 0; j < nj; ++j) im.qd_after[j] = im.mb->getJointVel(im.joint_body[j] - 1);
    im.collect_contacts(s == im.substeps - 1);
  }
  for (int f = 0; f < 2; ++f) {
    FootContact& fc = im.feet[f];
    fc.force_n = vec(im.foot_force_sum[f] / im.substeps);
    fc.in_contact = fc.point_count > 0;
    double wsum = 0.0;
    btVector3 c(0, 0, 0);
    for (std::size_t i = 0; i < fc.point_count; ++i) {
      const double w = std::max(0.0, bt(fc.points[i].force_n).dot(bt(fc.points[i].normal)));
      wsum += w;
      c += w * bt(fc.points[i].position_m);
    }
    if (wsum > 0.0) fc.cop_m = vec(c / wsum);
    else if (fc.point_count > 0) fc.cop_m = fc.points[0].position_m;
  }
  im.refresh_kinematics();
  ++step_;
  const bool finite = im.sample_sensors(step_, time_s(), scenario_.sensors, scenario_.physics.control_period_s);
  return finite ? SimStatus::ok : SimStatus::unstable;
}

}  // namespace comand::sim
