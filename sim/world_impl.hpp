#pragma once
// Private to the simulator: World::Impl (the Bullet objects and per-step state) and the small
// Bullet conversions the world's files share. The world is split by job:
//   world_model.cpp   bodies from the link tree, multibody, colliders, terrain, disturbances
//   world_ik.cpp      initial posture (leg inverse kinematics for feet on the terrain)
//   world_step.cpp    torques, one control period of physics, contacts
//   world_sensors.cpp sensor sampling, readings, ground truth
//   world.cpp         construction order, state setting and the test helpers

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "sim/bullet.hpp"
#include "sim/rng.hpp"
#include "sim/world.hpp"

namespace comand::sim {

inline btVector3 bt(const Vec3& v) { return {v[0], v[1], v[2]}; }
inline btQuaternion bt(const Quat& q) { return {q[0], q[1], q[2], q[3]}; }
inline btTransform bt(const Pose& p) { return btTransform(bt(p.rotation), bt(p.translation)); }
inline Vec3 vec(const btVector3& v) { return {v.x(), v.y(), v.z()}; }
inline Quat quat(const btQuaternion& q) { return {q.x(), q.y(), q.z(), q.w()}; }
inline Pose pose(const btTransform& t) { return {vec(t.getOrigin()), quat(t.getRotation())}; }

inline constexpr int kTerrainGroup = btBroadphaseProxy::StaticFilter;
inline constexpr int kRobotGroup = btBroadphaseProxy::DefaultFilter;

// Collision margin of boxes, cylinders (inside their outer size) and convex hulls (added around
// the mesh's hull: a hull collides 1 mm outside its vertices).
inline constexpr double kShapeMargin_m = 0.001;

// Coulomb friction reaches its full value above this joint speed (linear below).
inline constexpr double kFrictionVelocity_rad_s = 0.05;
// Position-error correction per step of the mimic joints' gear constraints (Bullet's erp).
inline constexpr double kMimicErp = 0.2;

struct MassPart {
  double m;
  btVector3 c;       // CoM in the body frame
  btMatrix3x3 I;     // about its own CoM, body axes
};

// Sample points of a collision shape in its link frame (box and hull vertices, cylinder rims,
// the sphere's lowest point along -z of `down_in_link`), for the initial height.
std::vector<btVector3> shape_points(const CollisionPrimitive& c, const btVector3& down_in_link);

// On a heightfield each foot box's bottom face is a grid of spheres (world_model.cpp, build()):
// their radius and centres, in the frame the box's transform S (link frame) maps from.
inline constexpr double kSoleSphereRadius_m = 0.004;
std::vector<btVector3> sole_sphere_centres(const btTransform& S, const btVector3& size);

struct World::Impl {
  // One Bullet body per movable link (the base and each movable joint's child link); fixed
  // children are merged into their body (exact: mass, CoM, inertia and shapes combined).
  struct Body {
    int link{-1};          // description link index of the body's own link
    int parent{-1};        // parent body index (-1 for the base)
    int joint{-1};         // joint index (-1 for the base)
    double mass{0.0};
    btVector3 inertia{0, 0, 0};  // principal moments
    btTransform com{btTransform::getIdentity()};  // principal CoM frame in the body link frame
    std::vector<MassPart> parts;
    std::vector<std::pair<btTransform, CollisionPrimitive>> shapes;  // in the body link frame
  };

  struct ScheduledPush {
    std::int64_t first{0}, end{0};  // physics steps [first, end)
    int body{0};
    btVector3 force{0, 0, 0};       // world
    btVector3 offset{0, 0, 0};      // application point in the body's link frame
  };

  struct ScheduledFriction {
    std::int64_t at{0};
    double mu{0.0};
  };

  struct Sample {
    std::uint64_t step{0};
    double time_s{0.0};
    std::vector<double> q, qd, tau;  // one per joint, sized at construction
    Quat imu_q{0, 0, 0, 1};
    Vec3 gyro{}, acc{};
  };

  std::vector<Body> bodies;
  std::vector<int> link_body;              // description link -> body
  std::vector<btTransform> link_in_body;   // description link frame in its body's link frame
  std::vector<int> joint_body;             // joint -> body (Bullet link index = body - 1)
  std::vector<double> effort, damping;

  std::unique_ptr<btDefaultCollisionConfiguration> collision_config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btDbvtBroadphase> broadphase;
  std::unique_ptr<btMultiBodyConstraintSolver> solver;
  std::unique_ptr<btMultiBodyDynamicsWorld> world;
  std::unique_ptr<btMultiBody> mb;
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  std::vector<std::unique_ptr<btMultiBodyJointLimitConstraint>> limits;  // null: no limit (continuous)
  std::vector<char> limit_active;
  // Mimic joints (RobotDescription::mimics): one coupling row each (MimicConstraint in
  // world_model.cpp, a gear constraint with the exact effective mass), always in the solver.
  std::vector<std::unique_ptr<btMultiBodyGearConstraint>> gears;
  std::vector<double> lower, upper, friction;
  std::unique_ptr<btCollisionShape> terrain_shape;
  std::unique_ptr<btCollisionShape> floor_shape;
  std::unique_ptr<btCollisionObject> terrain_object;
  std::unique_ptr<btCollisionObject> floor_object;

  btAlignedObjectArray<btQuaternion> scratch_q;
  btAlignedObjectArray<btVector3> scratch_v;
  std::vector<btVector3> omega_local, vel_local;  // per body, from compTreeLinkVelocities

  double h{0.001};
  int substeps{1};
  std::int64_t physics_step{0};
  std::vector<double> tau_cmd;     // applied during the current period
  std::vector<double> tau_latest;  // last command (clipped), held
  std::vector<std::vector<double>> tau_ring;  // commands by step, for the torque delay
  int torque_delay{0};
  std::vector<double> qd_before, qd_after;
  std::uint64_t saturations{0};
  double mu{0.8};

  std::vector<ScheduledPush> pushes;
  std::vector<ScheduledFriction> friction_changes;
  std::size_t next_friction{0};

  int left_body{-1}, right_body{-1};
  int imu_link{-1};
  int base_link{0};
  // The base frame in the base link's frame: the link's axes turned onto the mean sole
  // orientation at the nominal posture (identity when they agree), the rule control/ applies.
  btTransform base_frame{btTransform::getIdentity()};
  btVector3 imu_velocity_prev{0, 0, 0};

  // Contact accumulation of the current control period.
  btVector3 foot_force_sum[2];
  FootContact feet[2];
  std::size_t other_points{0};
  std::size_t self_points{0};
  int other_link{-1};
  btVector3 other_force{0, 0, 0};
  double max_penetration{0.0};

  // Sensors.
  std::vector<Sample> ring;
  Rng rng_encoder, rng_velocity, rng_torque, rng_imu;

  btTransform body_com_world(int b) const {
    if (b == 0) return mb->getBaseWorldTransform();
    return mb->getLink(b - 1).m_cachedWorldTransform;
  }
  btTransform body_link_world(int b) const { return body_com_world(b) * bodies[static_cast<std::size_t>(b)].com.inverse(); }
  btTransform link_world(int link) const {
    return body_link_world(link_body[static_cast<std::size_t>(link)]) * link_in_body[static_cast<std::size_t>(link)];
  }
  btVector3 body_omega_world(int b) const {
    return body_com_world(b).getBasis() * omega_local[static_cast<std::size_t>(b)];
  }
  btVector3 body_com_velocity_world(int b) const {
    return body_com_world(b).getBasis() * vel_local[static_cast<std::size_t>(b)];
  }
  btVector3 point_velocity_world(int b, const btVector3& p_world) const {
    return body_com_velocity_world(b) + body_omega_world(b).cross(p_world - body_com_world(b).getOrigin());
  }

  void refresh_kinematics() {
    mb->forwardKinematics(scratch_q, scratch_v);
    mb->updateCollisionObjectWorldTransforms(scratch_q, scratch_v);
    mb->compTreeLinkVelocities(omega_local.data(), vel_local.data());
  }

  // Contacts of one physics step into feet/other/self accumulators (last: record the points).
  void collect_contacts(bool last) noexcept;
  // Sensor sample at the end of a control period into ring[step % size]; false if non-finite.
  bool sample_sensors(std::uint64_t step, double time_s, const SensorNoise& noise, double period_s) noexcept;
};

}  // namespace comand::sim
