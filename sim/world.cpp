// World construction order, state setting and the helpers for tests and the scenario runner.
// The jobs live in their own files (sim/world_impl.hpp lists them).
#include "sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "sim/world_impl.hpp"

namespace comand::sim {

World::World(const Scenario& scenario) : World(scenario, load_robot_description(scenario.robot_yaml)) {}

World::World(const Scenario& scenario, RobotDescription robot)
    : scenario_(scenario), robot_(std::move(robot)), impl_(std::make_unique<Impl>()) {
  build();
  place_initial_state();
}

void World::place_initial_state() {
  Impl& im = *impl_;
  const PhysicsSettings& ph = scenario_.physics;
  const std::string where = scenario_.source.empty() ? std::string("scenario") : scenario_.source.string();
  // ---- Base frame: base link axes turned onto the soles at the nominal posture. ----
  const std::vector<double> zero(joint_count(), 0.0);
  const int ls = robot_.link_index(robot_.left_foot.sole_frame);
  const int rs = robot_.link_index(robot_.right_foot.sole_frame);
  if (ls >= 0 && rs >= 0 && robot_.nominal_posture_rad.size() == joint_count()) {
    set_state(Pose{}, robot_.nominal_posture_rad, zero);
    const btTransform base_inv = im.link_world(im.base_link).inverse();
    const btQuaternion a = (base_inv * im.link_world(ls)).getRotation();
    btQuaternion b = (base_inv * im.link_world(rs)).getRotation();
    if (a.dot(b) < 0.0) b = -b;
    const btQuaternion mean = (a + b).normalized();
    const double angle = 2.0 * std::asin(std::min(1.0, btVector3(mean.x(), mean.y(), mean.z()).length()));
    if (angle >= 1e-9) im.base_frame = btTransform(mean);
  }

  // ---- Initial state: posture, base yaw and xy, lowest sole corner on the terrain. ----
  std::vector<double> q0(joint_count(), 0.0);
  if (scenario_.initial.use_nominal_posture && robot_.nominal_posture_rad.size() == q0.size()) q0 = robot_.nominal_posture_rad;
  for (const auto& [name, value] : scenario_.initial.joint_positions_rad) {
    const int j = robot_.joint_index(name);
    if (j < 0)
      throw std::runtime_error(where + ": initial.joint_positions_rad." + name + " is not a joint of " +
                               robot_.urdf_path.string());
    q0[static_cast<std::size_t>(j)] = value;
  }
  robot_.apply_mimic(q0);  // a mimic joint starts where its leader puts it
  Pose base_pose;
  const double yaw = scenario_.initial.base_yaw_rad;
  base_pose.rotation = {0.0, 0.0, std::sin(0.5 * yaw), std::cos(0.5 * yaw)};
  base_pose.translation = {scenario_.initial.base_xy_m[0], scenario_.initial.base_xy_m[1], 0.0};
  set_state(base_pose, q0, zero);
  if (!ph.fixed_base && im.left_body >= 0 && im.right_body >= 0 && scenario_.initial.feet_on_terrain)
    place_feet_on_terrain(base_pose, q0);
  if (!ph.fixed_base && im.left_body >= 0 && im.right_body >= 0) {
    // The lowest point of the feet's collision shapes (not the sole rectangle: a foot box may
    // reach below the sole frame) touches the terrain.
    double gap = std::numeric_limits<double>::infinity();
    for (int body : {im.left_body, im.right_body}) {
      const btTransform link = im.body_link_world(body);
      const btVector3 down = link.getBasis().transpose() * btVector3(0, 0, -1);
      for (const auto& [T, c] : im.bodies[static_cast<std::size_t>(body)].shapes) {
        if (terrain_->kind() == TerrainSettings::Kind::rough && c.kind == CollisionPrimitive::Kind::box) {
          // The foot's sole spheres (build()): the vertical distance that brings each onto the
          // plane of the triangle under its centre, as the contacts measure it (terrain_contact_added).
          const btTransform S = T * bt(c.origin);
          for (const btVector3& at : sole_sphere_centres(S, bt(c.box_size_m))) {
            const btVector3 centre = link * (S * at);
            const auto n = terrain_->surface_normal(centre.x(), centre.y());
            const double h = terrain_->height_m(centre.x(), centre.y());
            gap = std::min(gap, centre.z() - h - kSoleSphereRadius_m / n[2]);  // vertical: the base moves up
          }
          continue;
        }
        for (const btVector3& q : shape_points(c, T.getBasis().transpose() * down)) {
          const btVector3 p = link * (T * q);
          const double margin = c.kind == CollisionPrimitive::Kind::convex_hull ? kShapeMargin_m : 0.0;
          gap = std::min(gap, p.z() - margin - terrain_->height_m(p.x(), p.y()));
        }
      }
    }
    base_pose.translation[2] += -gap + scenario_.initial.drop_height_m;
    set_state(base_pose, q0, zero);
  } else if (ph.fixed_base) {
    base_pose.translation[2] = 1.0;  // well clear of the ground
    set_state(base_pose, q0, zero);
  }
}

World::~World() {
  Impl& im = *impl_;
  if (im.world) {
    for (std::size_t j = 0; j < im.limits.size(); ++j)
      if (im.limit_active[j] != 0) im.world->removeMultiBodyConstraint(im.limits[j].get());
    for (auto& g : im.gears) im.world->removeMultiBodyConstraint(g.get());
    for (auto& c : im.colliders) im.world->removeCollisionObject(c.get());
    if (im.terrain_object) im.world->removeCollisionObject(im.terrain_object.get());
    if (im.floor_object) im.world->removeCollisionObject(im.floor_object.get());
    if (im.mb) im.world->removeMultiBody(im.mb.get());
  }
}

int World::joint_index(std::string_view name) const noexcept {
  for (std::size_t i = 0; i < robot_.joint_names.size(); ++i)
    if (robot_.joint_names[i] == name) return static_cast<int>(i);
  return -1;
}

double World::time_s() const noexcept { return static_cast<double>(step_) * scenario_.physics.control_period_s; }

void World::set_state(const Pose& base, std::span<const double> q_rad, std::span<const double> qd_rad_s,
                      const Vec3& base_linear_velocity_m_s, const Vec3& base_angular_velocity_rad_s) {
  Impl& im = *impl_;
  if (q_rad.size() != joint_count() || qd_rad_s.size() != joint_count())
    throw std::invalid_argument("World::set_state: expected " + std::to_string(joint_count()) + " joint values");
  // `base` is the base link's pose; Bullet's base is body 0's CoM frame.
  const btTransform base_com = bt(base) * im.base_frame.inverse() *
                               im.link_in_body[static_cast<std::size_t>(im.base_link)].inverse() * im.bodies[0].com;
  im.mb->setBaseWorldTransform(base_com);
  const btVector3 w = bt(base_angular_velocity_rad_s);
  // Velocity given at the base link origin; Bullet wants the CoM's.
  im.mb->setBaseVel(bt(base_linear_velocity_m_s) + w.cross(base_com.getOrigin() - bt(base.translation)));
  im.mb->setBaseOmega(w);
  for (std::size_t j = 0; j < joint_count(); ++j) {
    im.mb->setJointPos(im.joint_body[j] - 1, q_rad[j]);
    im.mb->setJointVel(im.joint_body[j] - 1, qd_rad_s[j]);
    im.tau_cmd[j] = 0.0;
    im.tau_latest[j] = 0.0;
  }
  for (auto& t : im.tau_ring) std::fill(t.begin(), t.end(), 0.0);
  im.refresh_kinematics();
  const int imu_body = im.link_body[static_cast<std::size_t>(im.imu_link)];
  im.imu_velocity_prev = im.point_velocity_world(imu_body, im.link_world(im.imu_link).getOrigin());
  // A noise-free sample of the new state so read_sensors() is valid before the first step.
  for (Impl::Sample& s : im.ring) {
    s.step = step_;
    s.time_s = time_s();
    for (std::size_t j = 0; j < joint_count(); ++j) {
      s.q[j] = q_rad[j];
      s.qd[j] = qd_rad_s[j];
      s.tau[j] = 0.0;
    }
    const btTransform imu = im.link_world(im.imu_link);
    s.imu_q = quat(imu.getRotation());
    s.gyro = vec(imu.getBasis().transpose() * im.body_omega_world(imu_body));
    s.acc = vec(imu.getBasis().transpose() * -im.world->getGravity());
  }
}

void World::last_joint_accelerations(std::span<double> qdd) const noexcept {
  const Impl& im = *impl_;
  for (std::size_t j = 0; j < std::min(qdd.size(), joint_count()); ++j)
    qdd[j] = (im.qd_after[j] - im.qd_before[j]) / im.h;
}

double World::probe_ground_height_m(double x, double y) const {
  const Impl& im = *impl_;
  const btVector3 from(x, y, 5.0), to(x, y, -5.0);  // short ray: GJK ray casts are relative-precision
  btCollisionWorld::ClosestRayResultCallback cb(from, to);
  cb.m_collisionFilterGroup = kRobotGroup;
  cb.m_collisionFilterMask = kTerrainGroup;
  im.world->rayTest(from, to, cb);
  if (!cb.hasHit()) return std::numeric_limits<double>::quiet_NaN();
  return cb.m_hitPointWorld.z();
}

void World::set_friction(double mu) noexcept {
  Impl& im = *impl_;
  im.mu = mu;
  im.terrain_object->setFriction(mu);
  if (im.floor_object) im.floor_object->setFriction(mu);
  // Contact points already in the manifolds cache their combined friction: update them too.
  const int nm = im.dispatcher->getNumManifolds();
  for (int m = 0; m < nm; ++m) {
    btPersistentManifold* pm = im.dispatcher->getManifoldByIndexInternal(m);
    const double f = pm->getBody0()->getFriction() * pm->getBody1()->getFriction();
    for (int p = 0; p < pm->getNumContacts(); ++p) pm->getContactPoint(p).m_combinedFriction = f;
  }
}

std::vector<double> World::state_vector() const {
  const Impl& im = *impl_;
  std::vector<double> s;
  const btTransform b = im.mb->getBaseWorldTransform();
  const btQuaternion q = b.getRotation();
  for (double v : {b.getOrigin().x(), b.getOrigin().y(), b.getOrigin().z(), q.x(), q.y(), q.z(), q.w()}) s.push_back(v);
  for (int i = 0; i < 3; ++i) s.push_back(im.mb->getBaseVel()[i]);
  for (int i = 0; i < 3; ++i) s.push_back(im.mb->getBaseOmega()[i]);
  for (std::size_t j = 0; j < joint_count(); ++j) {
    s.push_back(im.mb->getJointPos(im.joint_body[j] - 1));
    s.push_back(im.mb->getJointVel(im.joint_body[j] - 1));
    s.push_back(im.tau_cmd[j]);
  }
  s.push_back(time_s());
  SensorFrame f;
  read_sensors(f);
  for (std::size_t j = 0; j < joint_count(); ++j) s.push_back(f.joint_position_rad[j]);
  for (double v : f.imu_orientation) s.push_back(v);
  for (double v : f.imu_linear_acceleration_m_s2) s.push_back(v);
  return s;
}

}  // namespace comand::sim
