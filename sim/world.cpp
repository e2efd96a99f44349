#include "sim/world.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "sim/bullet.hpp"
#include "sim/rng.hpp"

namespace comand::sim {
namespace {

btVector3 bt(const Vec3& v) { return {v[0], v[1], v[2]}; }
btQuaternion bt(const Quat& q) { return {q[0], q[1], q[2], q[3]}; }
btTransform bt(const Pose& p) { return btTransform(bt(p.rotation), bt(p.translation)); }
Vec3 vec(const btVector3& v) { return {v.x(), v.y(), v.z()}; }
Quat quat(const btQuaternion& q) { return {q.x(), q.y(), q.z(), q.w()}; }
Pose pose(const btTransform& t) { return {vec(t.getOrigin()), quat(t.getRotation())}; }

// Inertia tensor from URDF order ixx ixy ixz iyy iyz izz.
btMatrix3x3 tensor(const std::array<double, 6>& i) {
  return btMatrix3x3(i[0], i[1], i[2], i[1], i[3], i[4], i[2], i[4], i[5]);
}

btMatrix3x3 parallel_axis(double m, const btVector3& d) {
  const double d2 = d.length2();
  return btMatrix3x3(m * (d2 - d.x() * d.x()), -m * d.x() * d.y(), -m * d.x() * d.z(),
                     -m * d.y() * d.x(), m * (d2 - d.y() * d.y()), -m * d.y() * d.z(),
                     -m * d.z() * d.x(), -m * d.z() * d.y(), m * (d2 - d.z() * d.z()));
}

btMatrix3x3 add(const btMatrix3x3& a, const btMatrix3x3& b) {
  btMatrix3x3 r;
  for (int i = 0; i < 3; ++i) r[i] = a[i] + b[i];
  return r;
}

// Physics-step index nearest to t (pushes and friction changes are quantised to physics steps).
std::int64_t to_steps(double t_s, double h_s) { return static_cast<std::int64_t>(std::llround(t_s / h_s)); }

// Coulomb friction reaches its full value above this joint speed (linear below).
constexpr double kFrictionVelocity_rad_s = 0.05;

constexpr int kTerrainGroup = btBroadphaseProxy::StaticFilter;
constexpr int kRobotGroup = btBroadphaseProxy::DefaultFilter;

struct MassPart {
  double m;
  btVector3 c;       // CoM in the body frame
  btMatrix3x3 I;     // about its own CoM, body axes
};

}  // namespace

struct World::Impl {
  // One Bullet body per movable link (the base and each revolute joint's child link); fixed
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
    std::array<double, kMaxJoints> q{}, qd{}, tau{};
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
  std::vector<std::unique_ptr<btMultiBodyJointLimitConstraint>> limits;
  std::vector<char> limit_active;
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
  std::array<double, kMaxJoints> tau_cmd{};     // applied during the current period
  std::array<double, kMaxJoints> tau_latest{};  // last command (clipped), held
  std::vector<std::array<double, kMaxJoints>> tau_ring;  // commands by step, for the torque delay
  int torque_delay{0};
  std::array<double, kMaxJoints> qd_before{}, qd_after{};
  std::uint64_t saturations{0};
  double mu{0.8};

  std::vector<ScheduledPush> pushes;
  std::vector<ScheduledFriction> friction_changes;
  std::size_t next_friction{0};

  int left_body{-1}, right_body{-1};
  int imu_link{-1};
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
};

World::World(const Scenario& scenario) : World(scenario, load_robot_description(scenario.robot_yaml)) {}

World::World(const Scenario& scenario, RobotDescription robot)
    : scenario_(scenario), robot_(std::move(robot)), impl_(std::make_unique<Impl>()) {
  Impl& im = *impl_;
  const PhysicsSettings& ph = scenario_.physics;
  const std::string where = scenario_.source.empty() ? std::string("scenario") : scenario_.source.string();
  if (robot_.joint_names.size() > kMaxJoints)
    throw std::runtime_error(robot_.urdf_path.string() + ": " + std::to_string(robot_.joint_names.size()) +
                             " joints, the simulator supports at most " + std::to_string(kMaxJoints));
  if (robot_.links.empty()) throw std::runtime_error(robot_.urdf_path.string() + ": no links");
  im.substeps = ph.substeps;
  im.h = ph.control_period_s / ph.substeps;
  terrain_ = std::make_unique<Terrain>(scenario_.terrain, scenario_.seed);
  im.mu = scenario_.terrain.friction;

  // ---- Bodies: merge fixed children into their movable ancestor. ----
  const std::size_t nl = robot_.links.size();
  im.link_body.assign(nl, -1);
  im.link_in_body.assign(nl, btTransform::getIdentity());
  for (std::size_t k = 0; k < nl; ++k) {
    const LinkDescription& l = robot_.links[k];
    if (l.parent < 0 || l.joint_kind == JointKind::revolute) {
      Impl::Body b;
      b.link = static_cast<int>(k);
      b.parent = l.parent < 0 ? -1 : im.link_body[static_cast<std::size_t>(l.parent)];
      b.joint = l.parent < 0 ? -1 : robot_.joint_index(l.joint_name);
      im.link_body[k] = static_cast<int>(im.bodies.size());
      im.bodies.push_back(std::move(b));
    } else {
      const auto p = static_cast<std::size_t>(l.parent);
      im.link_body[k] = im.link_body[p];
      im.link_in_body[k] = im.link_in_body[p] * bt(l.joint_origin);
    }
  }
  for (std::size_t k = 0; k < nl; ++k) {
    const LinkDescription& l = robot_.links[k];
    Impl::Body& b = im.bodies[static_cast<std::size_t>(im.link_body[k])];
    const btTransform& T = im.link_in_body[k];
    if (l.mass_kg > 0.0) {
      const btTransform C = T * bt(l.inertial_origin);
      const btMatrix3x3 R = C.getBasis();
      b.parts.push_back({l.mass_kg, C.getOrigin(), R * tensor(l.inertia_kgm2) * R.transpose()});
    }
    for (const CollisionPrimitive& c : l.collisions) b.shapes.emplace_back(T * bt(c.origin), c);
  }
  for (const ExtraMass& e : scenario_.extra_masses) {
    const int k = robot_.link_index(e.link);
    if (k < 0)
      throw std::runtime_error(where + ": extra_masses link '" + e.link + "' is not a link of " +
                               robot_.urdf_path.string());
    Impl::Body& b = im.bodies[static_cast<std::size_t>(im.link_body[static_cast<std::size_t>(k)])];
    b.parts.push_back({e.mass_kg, im.link_in_body[static_cast<std::size_t>(k)] * bt(e.offset_m),
                       btMatrix3x3(0, 0, 0, 0, 0, 0, 0, 0, 0)});
  }
  for (Impl::Body& b : im.bodies) {
    double m = 0.0;
    btVector3 mc(0, 0, 0);
    for (const MassPart& p : b.parts) {
      m += p.m;
      mc += p.m * p.c;
    }
    if (!(m > 0.0))
      throw std::runtime_error(robot_.urdf_path.string() + ": link '" + robot_.links[static_cast<std::size_t>(b.link)].name +
                               "' and its fixed children have no mass (a movable body needs mass)");
    const btVector3 c = mc / m;
    btMatrix3x3 I(0, 0, 0, 0, 0, 0, 0, 0, 0);
    for (const MassPart& p : b.parts) I = add(I, add(p.I, parallel_axis(p.m, p.c - c)));
    btMatrix3x3 rot;
    rot.setIdentity();
    btMatrix3x3 diag = I;
    diag.diagonalize(rot, 1e-14, 100);
    b.mass = m;
    b.inertia = btVector3(std::max(diag[0][0], 1e-9), std::max(diag[1][1], 1e-9), std::max(diag[2][2], 1e-9));
    b.com = btTransform(rot, c);
  }

  // ---- Bullet world. ----
  im.collision_config = std::make_unique<btDefaultCollisionConfiguration>();
  im.collision_config->setPlaneConvexMultipointIterations(5, 4);
  im.collision_config->setConvexConvexMultipointIterations(5, 4);
  im.dispatcher = std::make_unique<btCollisionDispatcher>(im.collision_config.get());
  im.broadphase = std::make_unique<btDbvtBroadphase>();
  im.solver = std::make_unique<btMultiBodyConstraintSolver>();
  im.world = std::make_unique<btMultiBodyDynamicsWorld>(im.dispatcher.get(), im.broadphase.get(),
                                                        im.solver.get(), im.collision_config.get());
  im.world->setGravity(bt(ph.gravity_m_s2));
  btContactSolverInfo& si = im.world->getSolverInfo();
  si.m_numIterations = ph.solver_iterations;
  si.m_erp2 = ph.contact_erp;
  si.m_globalCfm = 0.0;
  si.m_restitution = 0.0;
  si.m_splitImpulse = false;
  // Two friction directions (the first along the sliding velocity), each bounded by μ f_n. Bullet's
  // implicit cone friction for multibodies gives friction forces that do not oppose sliding
  // (measured: 40 % of μ g deceleration), so it is disabled.
  si.m_solverMode = SOLVER_USE_WARMSTARTING | SOLVER_SIMD | SOLVER_USE_2_FRICTION_DIRECTIONS |
                    SOLVER_DISABLE_IMPLICIT_CONE_FRICTION;
  si.m_leastSquaresResidualThreshold = 1e-10;
  // Pair order comes from proxy ids (assigned in construction order), so it is reproducible
  // without Bullet's per-step sorted copy (which allocates every step).
  im.world->getDispatchInfo().m_deterministicOverlappingPairs = false;

  // ---- Multibody. ----
  const int nlinks = static_cast<int>(im.bodies.size()) - 1;
  const Impl::Body& base = im.bodies[0];
  im.mb = std::make_unique<btMultiBody>(nlinks, base.mass, base.inertia, ph.fixed_base, false);
  im.joint_body.assign(robot_.joint_names.size(), -1);
  im.effort.assign(robot_.joint_names.size(), 0.0);
  im.damping.assign(robot_.joint_names.size(), 0.0);
  for (std::size_t bi = 1; bi < im.bodies.size(); ++bi) {
    const Impl::Body& b = im.bodies[bi];
    const Impl::Body& parent = im.bodies[static_cast<std::size_t>(b.parent)];
    const LinkDescription& l = robot_.links[static_cast<std::size_t>(b.link)];
    const btTransform joint_in_parent_link = im.link_in_body[static_cast<std::size_t>(l.parent)] * bt(l.joint_origin);
    const btTransform offset_a = parent.com.inverse() * joint_in_parent_link;  // joint in parent CoM frame
    const btTransform offset_b = b.com.inverse();                               // joint in own CoM frame
    const btQuaternion rot_parent_to_this = offset_b.getRotation() * offset_a.getRotation().inverse();
    im.mb->setupRevolute(static_cast<int>(bi) - 1, b.mass, b.inertia, b.parent - 1, rot_parent_to_this,
                         quatRotate(offset_b.getRotation(), bt(l.axis)), offset_a.getOrigin(),
                         -offset_b.getOrigin(), true);
    const auto j = static_cast<std::size_t>(b.joint);
    im.joint_body[j] = static_cast<int>(bi);
    im.effort[j] = l.effort_nm;
    im.damping[j] = ph.joint_damping ? l.damping_nms_rad : 0.0;
  }
  im.mb->setCanSleep(false);
  im.mb->setHasSelfCollision(ph.self_collision);
  im.mb->setLinearDamping(0.0);
  im.mb->setAngularDamping(0.0);
  im.mb->setUseGyroTerm(true);
  im.mb->setMaxCoordinateVelocity(1000.0);
  im.mb->setMaxAppliedImpulse(1000.0);
  im.mb->finalizeMultiDof();
  im.world->addMultiBody(im.mb.get());
  im.scratch_q.resize(nlinks + 1);
  im.scratch_v.resize(nlinks + 1);
  im.omega_local.assign(im.bodies.size(), btVector3(0, 0, 0));
  im.vel_local.assign(im.bodies.size(), btVector3(0, 0, 0));

  // Joint limits: Bullet's unilateral limit constraints, each in the solver only while its joint
  // is near a limit (a far limit cannot act within one step; this saves ~46 solver rows).
  im.limits.resize(robot_.joint_names.size());
  im.limit_active.assign(robot_.joint_names.size(), 0);
  im.lower.assign(robot_.joint_names.size(), 0.0);
  im.upper.assign(robot_.joint_names.size(), 0.0);
  im.friction.assign(robot_.joint_names.size(), 0.0);
  for (std::size_t j = 0; j < robot_.joint_names.size(); ++j) {
    const int link = im.joint_body[j] - 1;
    const LinkDescription& l = robot_.links[static_cast<std::size_t>(robot_.joint_link[j])];
    im.limits[j] = std::make_unique<btMultiBodyJointLimitConstraint>(im.mb.get(), link, l.lower_rad, l.upper_rad);
    im.lower[j] = l.lower_rad;
    im.upper[j] = l.upper_rad;
    im.friction[j] = ph.joint_friction ? l.friction_nm : 0.0;
  }

  // Colliders: one compound per body, children placed in the body's CoM frame. Bodies without
  // geometry get an empty compound that collides with nothing: Bullet solves a joint-limit
  // constraint only in its link collider's simulation island (no collider: never solved).
  // On a heightfield a box has one manifold of at most 4 points for all the triangles it touches;
  // a foot gets 1-3 points that change from step to step, and its force chatters (0 to 800 N while
  // standing still). There the bottom face of each foot box is resolved by a grid of small
  // spheres (one manifold each, stable sphere-triangle contacts) whose lowest points lie on the
  // face; the box itself is raised by kSoleSphereLift and still catches what rises between them.
  const bool sole_spheres = terrain_->kind() == TerrainSettings::Kind::rough;
  auto foot_link_body = [&](const FootDescription& f) {
    const int k = robot_.link_index(f.link);
    return k < 0 ? -1 : im.link_body[static_cast<std::size_t>(k)];
  };
  const int foot_bodies[2] = {foot_link_body(robot_.left_foot), foot_link_body(robot_.right_foot)};
  for (std::size_t bi = 0; bi < im.bodies.size(); ++bi) {
    const Impl::Body& b = im.bodies[bi];
    auto compound = std::make_unique<btCompoundShape>(false, static_cast<int>(b.shapes.size()));
    const bool foot = static_cast<int>(bi) == foot_bodies[0] || static_cast<int>(bi) == foot_bodies[1];
    for (const auto& [T, c] : b.shapes) {
      std::unique_ptr<btConvexInternalShape> s;
      switch (c.kind) {
        case CollisionPrimitive::Kind::box:
          if (sole_spheres && foot) {
            constexpr double kRadius = 0.004, kSpacing = 0.025, kSoleSphereLift = 0.001;
            const btVector3 size = bt(c.box_size_m);
            // The box axis most aligned with the link's z is the sole normal; its lower face the sole.
            const btMatrix3x3& R = T.getBasis();
            int up = 0;
            for (int a = 1; a < 3; ++a)
              if (std::abs(R[2][a]) > std::abs(R[2][up])) up = a;
            const double down = R[2][up] > 0.0 ? -1.0 : 1.0;
            const int u = (up + 1) % 3, v = (up + 2) % 3;
            const int nu = std::max(2, 1 + static_cast<int>(std::ceil((size[u] - 2 * kRadius) / kSpacing)));
            const int nv = std::max(2, 1 + static_cast<int>(std::ceil((size[v] - 2 * kRadius) / kSpacing)));
            for (int iu = 0; iu < nu; ++iu) {
              for (int iv = 0; iv < nv; ++iv) {
                btVector3 at(0, 0, 0);
                at[u] = -0.5 * size[u] + kRadius + iu * (size[u] - 2 * kRadius) / (nu - 1);
                at[v] = -0.5 * size[v] + kRadius + iv * (size[v] - 2 * kRadius) / (nv - 1);
                at[up] = down * (0.5 * size[up] - kRadius);
                auto sphere = std::make_unique<btSphereShape>(kRadius);
                compound->addChildShape(b.com.inverse() * T * btTransform(btQuaternion::getIdentity(), at),
                                        sphere.get());
                im.shapes.push_back(std::move(sphere));
              }
            }
            btVector3 lift(0, 0, 0);
            lift[up] = -down * 0.5 * kSoleSphereLift;
            btVector3 half = 0.5 * size;
            half[up] -= 0.5 * kSoleSphereLift;
            auto box = std::make_unique<btBoxShape>(half);
            box->setMargin(0.001);
            compound->addChildShape(b.com.inverse() * T * btTransform(btQuaternion::getIdentity(), lift), box.get());
            im.shapes.push_back(std::move(box));
            continue;
          }
          s = std::make_unique<btBoxShape>(0.5 * bt(c.box_size_m));
          break;
        case CollisionPrimitive::Kind::cylinder:
          s = std::make_unique<btCylinderShapeZ>(btVector3(c.radius_m, c.radius_m, 0.5 * c.length_m));
          break;
        case CollisionPrimitive::Kind::sphere:
          s = std::make_unique<btSphereShape>(c.radius_m);
          break;
      }
      if (c.kind != CollisionPrimitive::Kind::sphere) s->setMargin(0.001);  // keeps the outer size
      compound->addChildShape(b.com.inverse() * T, s.get());
      im.shapes.push_back(std::move(s));
    }
    auto col = std::make_unique<btMultiBodyLinkCollider>(im.mb.get(), static_cast<int>(bi) - 1);
    col->setCollisionShape(compound.get());
    col->setFriction(1.0);  // combined friction = product: the terrain carries μ
    col->setRestitution(0.0);
    col->setRollingFriction(0.0);
    col->setSpinningFriction(0.0);
    const int mask = b.shapes.empty() ? 0 : (ph.self_collision ? btBroadphaseProxy::AllFilter : kTerrainGroup);
    im.world->addCollisionObject(col.get(), kRobotGroup, mask);
    if (bi == 0) im.mb->setBaseCollider(col.get());
    else im.mb->getLink(static_cast<int>(bi) - 1).m_collider = col.get();
    im.shapes.push_back(std::move(compound));
    im.colliders.push_back(std::move(col));
  }

  // ---- Terrain. ----
  im.terrain_object = std::make_unique<btCollisionObject>();
  btTransform terrain_tr = btTransform::getIdentity();
  if (terrain_->kind() == TerrainSettings::Kind::rough) {
    const Terrain& t = *terrain_;
    auto hf = std::make_unique<btHeightfieldTerrainShape>(t.samples_x(), t.samples_y(), t.heights().data(),
                                                          t.min_height_m(), t.max_height_m(), 2, false);
    hf->setLocalScaling(btVector3(t.resolution_m(), t.resolution_m(), 1.0));
    hf->setMargin(0.0);
    terrain_tr.setOrigin(btVector3(0, 0, 0.5 * (t.min_height_m() + t.max_height_m())));
    im.terrain_shape = std::move(hf);
    // Safety floor below the patch.
    im.floor_shape = std::make_unique<btStaticPlaneShape>(btVector3(0, 0, 1), t.floor_height_m());
    im.floor_object = std::make_unique<btCollisionObject>();
    im.floor_object->setCollisionShape(im.floor_shape.get());
    im.floor_object->setFriction(im.mu);
    im.floor_object->setRestitution(0.0);
    im.world->addCollisionObject(im.floor_object.get(), kTerrainGroup, btBroadphaseProxy::AllFilter ^ kTerrainGroup);
  } else if (terrain_->kind() == TerrainSettings::Kind::slope && scenario_.terrain.slope_has_start) {
    // Flat box before the start line, inclined box after it; their top faces meet on the line.
    const TerrainSettings& ts = scenario_.terrain;
    const double d = ts.slope_direction_deg * std::numbers::pi / 180.0;
    const double a = ts.slope_angle_deg * std::numbers::pi / 180.0;
    constexpr double kLength = 50.0, kThickness = 2.0;  // small enough for 1e-9 m ray precision
    im.terrain_shape = std::make_unique<btBoxShape>(btVector3(0.5 * kLength, 0.5 * kLength, 0.5 * kThickness));
    im.terrain_shape->setMargin(0.001);
    const btQuaternion yaw(btVector3(0, 0, 1), d);
    const btVector3 dir(std::cos(d), std::sin(d), 0.0);
    terrain_tr = btTransform(yaw, dir * (ts.slope_start_m - 0.5 * kLength) + btVector3(0, 0, -0.5 * kThickness));
    const btQuaternion incline = yaw * btQuaternion(btVector3(0, 1, 0), -a);
    const btVector3 kink = dir * ts.slope_start_m;
    im.floor_shape = std::make_unique<btBoxShape>(btVector3(0.5 * kLength, 0.5 * kLength, 0.5 * kThickness));
    im.floor_shape->setMargin(0.001);
    im.floor_object = std::make_unique<btCollisionObject>();
    im.floor_object->setCollisionShape(im.floor_shape.get());
    im.floor_object->setWorldTransform(btTransform(incline, kink + quatRotate(incline, btVector3(0.5 * kLength, 0, -0.5 * kThickness))));
    im.floor_object->setFriction(im.mu);
    im.floor_object->setRestitution(0.0);
    im.world->addCollisionObject(im.floor_object.get(), kTerrainGroup, btBroadphaseProxy::AllFilter ^ kTerrainGroup);
  } else {
    im.terrain_shape = std::make_unique<btStaticPlaneShape>(bt(terrain_->plane_normal()), 0.0);
  }
  im.terrain_object->setCollisionShape(im.terrain_shape.get());
  im.terrain_object->setWorldTransform(terrain_tr);
  im.terrain_object->setFriction(im.mu);
  im.terrain_object->setRestitution(0.0);
  im.terrain_object->setRollingFriction(0.0);
  im.world->addCollisionObject(im.terrain_object.get(), kTerrainGroup, btBroadphaseProxy::AllFilter ^ kTerrainGroup);

  // ---- Feet, IMU, disturbances. ----
  auto foot_body = [&](const FootDescription& f) {
    const int k = robot_.link_index(f.link);
    return k < 0 ? -1 : im.link_body[static_cast<std::size_t>(k)];
  };
  im.left_body = foot_body(robot_.left_foot);
  im.right_body = foot_body(robot_.right_foot);
  im.imu_link = robot_.imu_frame.empty() ? robot_.link_index(robot_.links[0].name) : robot_.link_index(robot_.imu_frame);
  for (const Push& p : scenario_.pushes) {
    const int k = robot_.link_index(p.link);
    if (k < 0)
      throw std::runtime_error(where + ": pushes link '" + p.link + "' is not a link of " + robot_.urdf_path.string());
    Impl::ScheduledPush s;
    s.first = to_steps(p.start_s, im.h);
    s.end = s.first + std::max<std::int64_t>(1, to_steps(p.duration_s, im.h));
    s.body = im.link_body[static_cast<std::size_t>(k)];
    s.force = p.force_n * bt(p.direction).normalized();
    s.offset = im.link_in_body[static_cast<std::size_t>(k)] * bt(p.offset_m);
    im.pushes.push_back(s);
  }
  for (const FrictionChange& f : scenario_.friction_changes)
    im.friction_changes.push_back({to_steps(f.time_s, im.h), f.friction});

  // Sensors: ring of samples, long enough for the largest delay.
  const SensorNoise& sn = scenario_.sensors;
  const int max_delay = std::max({sn.encoder_delay_periods, sn.velocity_delay_periods, sn.torque_delay_periods,
                                  sn.imu_delay_periods, 0});
  im.ring.assign(static_cast<std::size_t>(max_delay) + 1, Impl::Sample{});
  im.torque_delay = scenario_.actuators.torque_delay_periods;
  im.tau_ring.assign(static_cast<std::size_t>(im.torque_delay) + 1, std::array<double, kMaxJoints>{});
  im.rng_encoder.reseed(scenario_.seed * 4 + 1);
  im.rng_velocity.reseed(scenario_.seed * 4 + 2);
  im.rng_torque.reseed(scenario_.seed * 4 + 3);
  im.rng_imu.reseed(scenario_.seed * 4 + 4);

  // ---- Initial state: posture, base yaw and xy, lowest sole point on the terrain. ----
  std::vector<double> q0(joint_count(), 0.0);
  if (scenario_.initial.use_nominal_posture && robot_.nominal_posture_rad.size() == q0.size()) q0 = robot_.nominal_posture_rad;
  for (const auto& [name, value] : scenario_.initial.joint_positions_rad) {
    const int j = robot_.joint_index(name);
    if (j < 0)
      throw std::runtime_error(where + ": initial.joint_positions_rad." + name + " is not a joint of " +
                               robot_.urdf_path.string());
    q0[static_cast<std::size_t>(j)] = value;
  }
  Pose base_pose;
  const double yaw = scenario_.initial.base_yaw_rad;
  base_pose.rotation = {0.0, 0.0, std::sin(0.5 * yaw), std::cos(0.5 * yaw)};
  base_pose.translation = {scenario_.initial.base_xy_m[0], scenario_.initial.base_xy_m[1], 0.0};
  const std::vector<double> zero(joint_count(), 0.0);
  set_state(base_pose, q0, zero);
  if (!ph.fixed_base && im.left_body >= 0 && im.right_body >= 0 && scenario_.initial.feet_on_terrain)
    place_feet_on_terrain(base_pose, q0);
  if (!ph.fixed_base && im.left_body >= 0 && im.right_body >= 0) {
    double gap = std::numeric_limits<double>::infinity();
    for (const FootDescription* f : {&robot_.left_foot, &robot_.right_foot}) {
      const btTransform sole = im.link_world(robot_.link_index(f->sole_frame));
      // Over the whole sole, not only its corners: a bump under the middle of a sole counts.
      constexpr int kGrid = 11;
      for (int ix = 0; ix < kGrid; ++ix)
        for (int iy = 0; iy < kGrid; ++iy) {
          const double x = robot_.sole_x_min_m + (robot_.sole_x_max_m - robot_.sole_x_min_m) * ix / (kGrid - 1);
          const double y = robot_.sole_y_min_m + (robot_.sole_y_max_m - robot_.sole_y_min_m) * iy / (kGrid - 1);
          const btVector3 p = sole * btVector3(x, y, 0.0);
          gap = std::min(gap, p.z() - terrain_->height_m(p.x(), p.y()));
        }
    }
    base_pose.translation[2] += -gap + scenario_.initial.drop_height_m;
    set_state(base_pose, q0, zero);
  } else if (ph.fixed_base) {
    base_pose.translation[2] = 1.0;  // well clear of the ground
    set_state(base_pose, q0, zero);
  }
}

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
  const btVector3 centre_local(0.5 * (robot_.sole_x_min_m + robot_.sole_x_max_m),
                               0.5 * (robot_.sole_y_min_m + robot_.sole_y_max_m), 0.0);
  const double hx = 0.5 * (robot_.sole_x_max_m - robot_.sole_x_min_m);
  const double hy = 0.5 * (robot_.sole_y_max_m - robot_.sole_y_min_m);
  struct FootTarget {
    int sole_link = -1;
    std::vector<std::size_t> joints;  // simulator joint indices on the path base -> sole
    btTransform target;
  };
  std::array<FootTarget, 2> feet;
  double base_z = 0.0;
  const std::array<const FootDescription*, 2> descs{&robot_.left_foot, &robot_.right_foot};
  for (std::size_t f = 0; f < 2; ++f) {
    FootTarget& ft = feet[f];
    ft.sole_link = robot_.link_index(descs[f]->sole_frame);
    for (int l = ft.sole_link; l > 0; l = robot_.links[static_cast<std::size_t>(l)].parent) {
      if (robot_.links[static_cast<std::size_t>(l)].joint_kind != JointKind::revolute) continue;
      for (std::size_t j = 0; j < robot_.joint_link.size(); ++j)
        if (robot_.joint_link[j] == l) ft.joints.push_back(j);
    }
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
        set_state(base_pose, q0, zero);
        const std::array<double, 6> e2 = pose_error(ft.target, im.link_world(ft.sole_link));
        q0[j] = saved;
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

World::~World() {
  Impl& im = *impl_;
  if (im.world) {
    for (std::size_t j = 0; j < im.limits.size(); ++j)
      if (im.limit_active[j] != 0) im.world->removeMultiBodyConstraint(im.limits[j].get());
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

SimStatus World::step() noexcept {
  Impl& im = *impl_;
  const std::size_t nj = joint_count();
  im.foot_force_sum[0] = im.foot_force_sum[1] = btVector3(0, 0, 0);
  if (im.torque_delay > 0) {
    const std::size_t n = im.tau_ring.size();
    im.tau_ring[step_ % n] = im.tau_latest;
    const auto d = static_cast<std::uint64_t>(im.torque_delay);
    if (step_ >= d) im.tau_cmd = im.tau_ring[(step_ - d) % n];
    else im.tau_cmd.fill(0.0);  // nothing commanded yet reaches the joints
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

    // Contacts of this physics step.
    const bool last = (s == im.substeps - 1);
    if (last) {
      im.feet[0] = im.feet[1] = FootContact{};
      im.other_points = 0;
      im.self_points = 0;
      im.other_link = -1;
      im.other_force = btVector3(0, 0, 0);
      im.max_penetration = 0.0;
    }
    const int nm = im.dispatcher->getNumManifolds();
    for (int m = 0; m < nm; ++m) {
      const btPersistentManifold* pm = im.dispatcher->getManifoldByIndexInternal(m);
      const auto* ca = btMultiBodyLinkCollider::upcast(pm->getBody0());
      const auto* cb = btMultiBodyLinkCollider::upcast(pm->getBody1());
      if (ca != nullptr && cb != nullptr) {  // robot-robot (self-collision)
        if (s == im.substeps - 1)
          for (int p = 0; p < pm->getNumContacts(); ++p)
            if (pm->getContactPoint(p).getDistance() <= 0.0) ++im.self_points;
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
        const btVector3 force = impulse / im.h;
        const int foot = body == im.left_body ? 0 : (body == im.right_body ? 1 : -1);
        if (foot >= 0) im.foot_force_sum[foot] += force;
        if (!last) continue;
        const double pen = std::max(0.0, -pt.getDistance());
        im.max_penetration = std::max(im.max_penetration, pen);
        if (foot >= 0) {
          FootContact& fc = im.feet[foot];
          if (fc.point_count < kMaxFootContactPoints) {
            ContactPoint& cp = fc.points[fc.point_count++];
            cp.position_m = vec(robot_is_a ? pt.getPositionWorldOnB() : pt.getPositionWorldOnA());
            cp.normal = vec(normal);
            cp.force_n = vec(force);
            cp.penetration_m = pen;
          }
        } else {
          if (im.other_points == 0) im.other_link = im.bodies[static_cast<std::size_t>(body)].link;
          ++im.other_points;
          im.other_force += force;
        }
      }
    }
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

  // Sensors sampled at the end of the period.
  Impl::Sample& smp = im.ring[step_ % im.ring.size()];
  const SensorNoise& sn = scenario_.sensors;
  smp.step = step_;
  smp.time_s = time_s();
  bool finite = true;
  for (std::size_t j = 0; j < nj; ++j) {
    const int link = im.joint_body[j] - 1;
    double q = im.mb->getJointPos(link);
    double qd = im.mb->getJointVel(link);
    finite = finite && std::isfinite(q) && std::isfinite(qd);
    if (sn.encoder_noise_std_rad > 0.0) q += sn.encoder_noise_std_rad * im.rng_encoder.gaussian();
    if (sn.encoder_resolution_rad > 0.0) q = sn.encoder_resolution_rad * std::round(q / sn.encoder_resolution_rad);
    if (sn.velocity_noise_std_rad_s > 0.0) qd += sn.velocity_noise_std_rad_s * im.rng_velocity.gaussian();
    double tau = im.tau_cmd[j];
    if (sn.torque_noise_std_nm > 0.0) tau += sn.torque_noise_std_nm * im.rng_torque.gaussian();
    smp.q[j] = q;
    smp.qd[j] = qd;
    smp.tau[j] = tau;
  }
  const int imu_body = im.link_body[static_cast<std::size_t>(im.imu_link)];
  const btTransform imu = im.link_world(im.imu_link);
  const btMatrix3x3 Rt = imu.getBasis().transpose();
  const btVector3 v_imu = im.point_velocity_world(imu_body, imu.getOrigin());
  const btVector3 a_world = (v_imu - im.imu_velocity_prev) / scenario_.physics.control_period_s;
  im.imu_velocity_prev = v_imu;
  btQuaternion q_imu = imu.getRotation();
  btVector3 gyro = Rt * im.body_omega_world(imu_body);
  btVector3 acc = Rt * (a_world - im.world->getGravity());
  if (sn.imu_orientation_noise_std_rad > 0.0) {
    const double s = sn.imu_orientation_noise_std_rad;
    const btVector3 d(s * im.rng_imu.gaussian(), s * im.rng_imu.gaussian(), s * im.rng_imu.gaussian());
    const double a = d.length();
    if (a > 0.0) q_imu = q_imu * btQuaternion(d / a, a);
  }
  if (sn.imu_gyro_noise_std_rad_s > 0.0)
    for (int i = 0; i < 3; ++i) gyro[i] += sn.imu_gyro_noise_std_rad_s * im.rng_imu.gaussian();
  if (sn.imu_accel_noise_std_m_s2 > 0.0)
    for (int i = 0; i < 3; ++i) acc[i] += sn.imu_accel_noise_std_m_s2 * im.rng_imu.gaussian();
  smp.imu_q = quat(q_imu.normalized());
  smp.gyro = vec(gyro);
  smp.acc = vec(acc);
  const btVector3 bp = im.mb->getBasePos();
  finite = finite && std::isfinite(bp.x()) && std::isfinite(bp.y()) && std::isfinite(bp.z());
  return finite ? SimStatus::ok : SimStatus::unstable;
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
  const btTransform base = im.body_link_world(0);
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
}

void World::set_state(const Pose& base, std::span<const double> q_rad, std::span<const double> qd_rad_s,
                      const Vec3& base_linear_velocity_m_s, const Vec3& base_angular_velocity_rad_s) {
  Impl& im = *impl_;
  if (q_rad.size() != joint_count() || qd_rad_s.size() != joint_count())
    throw std::invalid_argument("World::set_state: expected " + std::to_string(joint_count()) + " joint values");
  const btTransform base_com = bt(base) * im.bodies[0].com;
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
  for (auto& t : im.tau_ring) t.fill(0.0);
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
