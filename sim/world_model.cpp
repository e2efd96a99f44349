// World model building: bodies from the link tree (fixed links merged), the Bullet multibody,
// colliders (primitives and convex hulls of meshes), terrain objects, disturbances, sensor rings.
#include <algorithm>
#include <mutex>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include "sim/world_impl.hpp"

namespace comand::sim {
namespace {

// Sphere contacts on the heightfield get the normal and distance of the terrain surface under
// the sphere's centre. Bullet's sphere-triangle test reports, for a triangle next to the one the
// sphere stands on, a contact on the shared edge whose normal points from the edge to the centre
// (up to 45 degrees off the ground normal); its persistent manifold then keeps that normal while
// the sphere slides, so a foot moving over flat heightfield ground met a 45-degree ramp at every
// triangle edge (the toe "caught" at lift-off, the foot pitched 37 degrees; a standing foot
// was pushed sideways). The surface under the centre is the triangle height_m() describes, so the
// corrected contact is the one an exact smooth-sided test would give for that triangle.
bool terrain_contact_added(btManifoldPoint& cp, const btCollisionObjectWrapper* w0, int, int,
                           const btCollisionObjectWrapper* w1, int, int) {
  const bool terrain_is_0 = w0->getCollisionObject()->getCollisionShape()->getShapeType() == TERRAIN_SHAPE_PROXYTYPE;
  const bool terrain_is_1 = w1->getCollisionObject()->getCollisionShape()->getShapeType() == TERRAIN_SHAPE_PROXYTYPE;
  if (terrain_is_0 == terrain_is_1) return false;
  const btCollisionObjectWrapper* tw = terrain_is_0 ? w0 : w1;
  const btCollisionObjectWrapper* rw = terrain_is_0 ? w1 : w0;
  const auto* terrain = static_cast<const Terrain*>(tw->getCollisionObject()->getUserPointer());
  if (terrain == nullptr || rw->getCollisionShape()->getShapeType() != SPHERE_SHAPE_PROXYTYPE) return false;
  const double r = static_cast<const btSphereShape*>(rw->getCollisionShape())->getRadius();
  const btVector3 c = rw->getWorldTransform().getOrigin();
  const std::array<double, 3> nn = terrain->surface_normal(c.x(), c.y());
  const btVector3 n(nn[0], nn[1], nn[2]);  // up, out of the ground
  const btVector3 ground(c.x(), c.y(), terrain->height_m(c.x(), c.y()));
  const double d = (c - ground).dot(n) - r;  // signed gap of the sphere to the triangle's plane
  const btVector3 on_sphere = c - r * n;
  const btVector3 on_ground = on_sphere - d * n;
  // Bullet's convention: positionWorldOnA = positionWorldOnB + normalWorldOnB * distance.
  const btVector3 pa = terrain_is_0 ? on_ground : on_sphere;
  const btVector3 pb = terrain_is_0 ? on_sphere : on_ground;
  cp.m_normalWorldOnB = terrain_is_0 ? -n : n;
  cp.m_distance1 = d;
  cp.m_positionWorldOnA = pa;
  cp.m_positionWorldOnB = pb;
  cp.m_localPointA = w0->getCollisionObject()->getWorldTransform().invXform(pa);
  cp.m_localPointB = w1->getCollisionObject()->getWorldTransform().invXform(pb);
  return true;
}


// A mimic joint's coupling q̇_m − k q̇_l = −erp (q_m − k q_l − b) / h as one row of the multibody.
// Bullet's btMultiBodyGearConstraint puts the two joints' entries in its A and B Jacobians, and
// fillMultiBodyConstraint then takes the row's effective mass as J_A M⁻¹ J_Aᵀ + J_B M⁻¹ J_Bᵀ:
// for two joints of one multibody the cross term 2 J_A M⁻¹ J_Bᵀ is missing. Where the joints'
// motions are strongly coupled in M⁻¹ (a split knee's light mid link: the cross term is nearly
// minus the sum) each sequential-impulse pass then overshoots by nearly 100 % and the row never
// converges (coman_knee fell within 0.11 s, mimic error 44 rad). Here both entries sit in the
// A Jacobian (B is zero), which gives the exact effective mass Φ M⁻¹ Φᵀ with Φ = e_m − k e_l.
class MimicConstraint final : public btMultiBodyGearConstraint {
 public:
  MimicConstraint(btMultiBody* mb, int mimic_link, int leader_link, double multiplier, double offset)
      : btMultiBodyGearConstraint(mb, mimic_link, mb, leader_link, btVector3(0, 0, 0), btVector3(0, 0, 0),
                                  btMatrix3x3::getIdentity(), btMatrix3x3::getIdentity()) {
    setGearRatio(-multiplier);
    setRelativePositionTarget(offset);
  }

  void createConstraintRows(btMultiBodyConstraintArray& rows, btMultiBodyJacobianData& data,
                            const btContactSolverInfo& info) override {
    if (m_numDofsFinalized != m_jacSizeBoth) finalizeMultiDof();
    if (m_numDofsFinalized != m_jacSizeBoth || m_maxAppliedImpulse == 0.0) return;
    const int a = 6 + m_bodyA->getLink(m_linkA).m_dofOffset;
    const int b = 6 + m_bodyA->getLink(m_linkB).m_dofOffset;
    btScalar* ja = jacobianA(0);
    btScalar* jb = jacobianB(0);
    for (int i = 0; i < m_jacSizeA; ++i) ja[i] = 0.0;
    for (int i = 0; i < m_jacSizeBoth - m_jacSizeA; ++i) jb[i] = 0.0;
    ja[a] = 1.0;
    ja[b] += m_gearRatio;
    const double error = m_bodyA->getJointPos(m_linkA) + m_gearRatio * m_bodyA->getJointPos(m_linkB) - m_relativePositionTarget;
    const btVector3 zero(0, 0, 0);
    btMultiBodySolverConstraint& row = rows.expandNonInitializing();
    fillMultiBodyConstraint(row, data, ja, jb, zero, zero, zero, zero, m_erp * error, info, -m_maxAppliedImpulse,
                            m_maxAppliedImpulse, false, 1.0, false, 0.0);
    row.m_orgConstraint = this;
    row.m_orgDofIndex = 0;
    row.m_contactNormal1.setZero();
    row.m_contactNormal2.setZero();
    row.m_relpos1CrossNormal.setZero();
    row.m_relpos2CrossNormal.setZero();
  }
};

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

}  // namespace

std::vector<btVector3> shape_points(const CollisionPrimitive& c, const btVector3& down_in_link) {
  std::vector<btVector3> pts;
  const btTransform T = bt(c.origin);
  switch (c.kind) {
    case CollisionPrimitive::Kind::box:
      // A grid over every face, not only the corners: on rough ground a bump under the middle of
      // a sole is what touches first.
      for (int axis = 0; axis < 3; ++axis)
        for (double side : {-0.5, 0.5})
          for (int i = 0; i <= 10; ++i)
            for (int k = 0; k <= 10; ++k) {
              btVector3 f;
              f[axis] = side;
              f[(axis + 1) % 3] = -0.5 + 0.1 * i;
              f[(axis + 2) % 3] = -0.5 + 0.1 * k;
              pts.push_back(T * btVector3(f.x() * c.box_size_m[0], f.y() * c.box_size_m[1], f.z() * c.box_size_m[2]));
            }
      break;
    case CollisionPrimitive::Kind::cylinder:
      for (int k = 0; k < 64; ++k) {
        const double a = 2.0 * std::numbers::pi * k / 64.0;
        for (double z : {-0.5, 0.5})
          pts.push_back(T * btVector3(c.radius_m * std::cos(a), c.radius_m * std::sin(a), z * c.length_m));
      }
      break;
    case CollisionPrimitive::Kind::sphere:
      pts.push_back(T.getOrigin() + c.radius_m * down_in_link.normalized());
      break;
    case CollisionPrimitive::Kind::convex_hull:
      for (const Vec3& p : c.points_m) pts.push_back(T * bt(p));
      break;
  }
  return pts;
}

std::vector<btVector3> sole_sphere_centres(const btTransform& S, const btVector3& size) {
  constexpr double kRadius = kSoleSphereRadius_m, kSpacing = 0.025;
  // The box axis most aligned with the link's z is the sole normal; its lower face the sole.
  const btMatrix3x3& R = S.getBasis();
  int up = 0;
  for (int a = 1; a < 3; ++a)
    if (std::abs(R[2][a]) > std::abs(R[2][up])) up = a;
  const double down = R[2][up] > 0.0 ? -1.0 : 1.0;
  const int u = (up + 1) % 3, v = (up + 2) % 3;
  const int nu = std::max(2, 1 + static_cast<int>(std::ceil((size[u] - 2 * kRadius) / kSpacing)));
  const int nv = std::max(2, 1 + static_cast<int>(std::ceil((size[v] - 2 * kRadius) / kSpacing)));
  std::vector<btVector3> centres;
  for (int iu = 0; iu < nu; ++iu) {
    for (int iv = 0; iv < nv; ++iv) {
      btVector3 at(0, 0, 0);
      at[u] = -0.5 * size[u] + kRadius + iu * (size[u] - 2 * kRadius) / (nu - 1);
      at[v] = -0.5 * size[v] + kRadius + iv * (size[v] - 2 * kRadius) / (nv - 1);
      at[up] = down * (0.5 * size[up] - kRadius);
      centres.push_back(at);
    }
  }
  return centres;
}

void World::build() {
  Impl& im = *impl_;
  const PhysicsSettings& ph = scenario_.physics;
  const std::string where = scenario_.source.empty() ? std::string("scenario") : scenario_.source.string();
  if (robot_.links.empty()) throw std::runtime_error(robot_.urdf_path.string() + ": no links");
  const std::size_t nj = robot_.joint_names.size();
  im.substeps = ph.substeps;
  im.h = ph.control_period_s / ph.substeps;
  terrain_ = std::make_unique<Terrain>(scenario_.terrain, scenario_.seed);
  im.mu = scenario_.terrain.friction;
  im.base_link = robot_.base_link;

  // ---- Bodies: merge fixed children into their movable ancestor. ----
  const std::size_t nl = robot_.links.size();
  im.link_body.assign(nl, -1);
  im.link_in_body.assign(nl, btTransform::getIdentity());
  for (std::size_t k = 0; k < nl; ++k) {
    const LinkDescription& l = robot_.links[k];
    if (l.parent < 0 || is_movable(l.joint_kind)) {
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
    for (const CollisionPrimitive& c : l.collisions) b.shapes.emplace_back(T, c);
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
                               "' and its fixed children have no mass (a movable body needs mass in the simulator)");
    const btVector3 c = mc / m;
    btMatrix3x3 I(0, 0, 0, 0, 0, 0, 0, 0, 0);
    for (const MassPart& p : b.parts) I = add(I, add(p.I, parallel_axis(p.m, p.c - c)));
    btMatrix3x3 rot;
    rot.setIdentity();
    btMatrix3x3 diag = I;
    diag.diagonalize(rot, 1e-14, 100);
    // Inertia floor (the model applies the same): a solid sphere of kMinInertiaRadius_m.
    const double floor = 0.4 * m * kMinInertiaRadius_m * kMinInertiaRadius_m;
    b.mass = m;
    b.inertia = btVector3(std::max(diag[0][0], floor), std::max(diag[1][1], floor), std::max(diag[2][2], floor));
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
  im.joint_body.assign(nj, -1);
  im.effort.assign(nj, 0.0);
  im.damping.assign(nj, 0.0);
  for (std::size_t bi = 1; bi < im.bodies.size(); ++bi) {
    const Impl::Body& b = im.bodies[bi];
    const Impl::Body& parent = im.bodies[static_cast<std::size_t>(b.parent)];
    const LinkDescription& l = robot_.links[static_cast<std::size_t>(b.link)];
    const btTransform joint_in_parent_link = im.link_in_body[static_cast<std::size_t>(l.parent)] * bt(l.joint_origin);
    const btTransform offset_a = parent.com.inverse() * joint_in_parent_link;  // joint in parent CoM frame
    const btTransform offset_b = b.com.inverse();                               // joint in own CoM frame
    const btQuaternion rot_parent_to_this = offset_b.getRotation() * offset_a.getRotation().inverse();
    const btVector3 axis = quatRotate(offset_b.getRotation(), bt(l.axis));
    if (l.joint_kind == JointKind::prismatic)
      im.mb->setupPrismatic(static_cast<int>(bi) - 1, b.mass, b.inertia, b.parent - 1, rot_parent_to_this, axis,
                            offset_a.getOrigin(), -offset_b.getOrigin(), true);
    else
      im.mb->setupRevolute(static_cast<int>(bi) - 1, b.mass, b.inertia, b.parent - 1, rot_parent_to_this, axis,
                           offset_a.getOrigin(), -offset_b.getOrigin(), true);
    const auto j = static_cast<std::size_t>(b.joint);
    im.joint_body[j] = static_cast<int>(bi);
    im.effort[j] = l.effort_nm;
    // Damping b acts as b / (1 + h b / I) (implicit Euler; I = this body's own inertia about the
    // axis, a lower bound of what the joint drives): applied explicitly, a damping the step cannot
    // resolve (h b > 2 I, e.g. 3 N m s/rad on a light wrist) would diverge.
    const btVector3 a = bt(l.axis);
    double inertia = b.mass;
    if (l.joint_kind != JointKind::prismatic) {
      const btVector3 ap = b.com.getBasis().transpose() * a;
      const btVector3 c = b.com.getOrigin();
      const btVector3 r = c - c.dot(a) * a;
      inertia = b.inertia.x() * ap.x() * ap.x() + b.inertia.y() * ap.y() * ap.y() + b.inertia.z() * ap.z() * ap.z() +
                b.mass * r.length2();
    }
    const double damping = ph.joint_damping ? l.damping_nms_rad : 0.0;
    im.damping[j] = damping / (1.0 + im.h * damping / inertia);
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
  // Continuous joints have none.
  im.limits.resize(nj);
  im.limit_active.assign(nj, 0);
  im.lower.assign(nj, 0.0);
  im.upper.assign(nj, 0.0);
  im.friction.assign(nj, 0.0);
  for (std::size_t j = 0; j < nj; ++j) {
    const int link = im.joint_body[j] - 1;
    const LinkDescription& l = robot_.links[static_cast<std::size_t>(robot_.joint_link[j])];
    if (std::isfinite(l.lower_rad) && std::isfinite(l.upper_rad))
      im.limits[j] = std::make_unique<btMultiBodyJointLimitConstraint>(im.mb.get(), link, l.lower_rad, l.upper_rad);
    im.lower[j] = l.lower_rad;
    im.upper[j] = l.upper_rad;
    im.friction[j] = ph.joint_friction ? l.friction_nm : 0.0;
  }
  // Mimic joints: Bullet's gear constraint between the mimic joint's link (A) and its leader's (B)
  // enforces v_A + r v_B = 0 with r = -multiplier, and corrects the position error
  // q_A - multiplier q_B - offset with kMimicErp per step (measured: from a 0.35 rad error it
  // holds the relation to 1e-4 rad within 1 s while the leader is driven).
  for (const MimicJoint& m : robot_.mimics) {
    const int a = im.joint_body[static_cast<std::size_t>(m.joint)] - 1;
    const int b = im.joint_body[static_cast<std::size_t>(m.leader)] - 1;
    auto gear = std::make_unique<MimicConstraint>(im.mb.get(), a, b, m.multiplier, m.offset);
    gear->setErp(kMimicErp);
    gear->setMaxAppliedImpulse(1e6);
    im.world->addMultiBodyConstraint(gear.get());
    im.gears.push_back(std::move(gear));
  }

  // Colliders: one compound per body, children placed in the body's CoM frame. Bodies without
  // geometry get an empty compound that collides with nothing: Bullet solves a joint-limit
  // constraint only in its link collider's simulation island (no collider: never solved).
  // On a heightfield a box has one manifold of at most 4 points for all the triangles it touches;
  // a foot gets 1-3 points that change from step to step, and its force chatters (0 to 800 N while
  // standing still). There the bottom face of each foot box is resolved by a grid of small
  // spheres (one manifold each, stable sphere-triangle contacts) whose lowest points lie on the
  // face, and the box itself is left out: Bullet's box-triangle contacts (GJK/EPA against a
  // zero-thickness triangle) come with normals along the ground and depths of 5-14 mm when a box
  // edge grazes a triangle, and each such contact threw the robot with 2-10 kN for a step (a
  // perfectly flat heightfield made COMAN fall at 2.9 s; with spheres only it walks like on the
  // plane). The grid (spacing below 2.5 cm) leaves no gap a smooth terrain can rise through.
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
            const btTransform S = T * bt(c.origin);  // the box in the body's link frame
            for (const btVector3& at : sole_sphere_centres(S, bt(c.box_size_m))) {
              auto sphere = std::make_unique<btSphereShape>(kSoleSphereRadius_m);
              compound->addChildShape(b.com.inverse() * S * btTransform(btQuaternion::getIdentity(), at), sphere.get());
              im.shapes.push_back(std::move(sphere));
            }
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
        case CollisionPrimitive::Kind::convex_hull: {
          auto hull = std::make_unique<btConvexHullShape>();
          for (const Vec3& p : c.points_m) hull->addPoint(bt(p), false);
          hull->recalcLocalAabb();
          hull->optimizeConvexHull();  // keep only the hull's vertices
          s = std::move(hull);
          break;
        }
      }
      // Boxes and cylinders keep their outer size with a margin; a hull grows by it (1 mm).
      if (c.kind != CollisionPrimitive::Kind::sphere) s->setMargin(kShapeMargin_m);
      compound->addChildShape(b.com.inverse() * T * bt(c.origin), s.get());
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
  if (terrain_->kind() == TerrainSettings::Kind::rough) {
    static std::once_flag installed;
    std::call_once(installed, [] { gContactAddedCallback = &terrain_contact_added; });
    im.terrain_object->setUserPointer(const_cast<Terrain*>(terrain_.get()));
    im.terrain_object->setCollisionFlags(im.terrain_object->getCollisionFlags() |
                                         btCollisionObject::CF_CUSTOM_MATERIAL_CALLBACK);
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
  im.imu_link = robot_.imu_frame.empty() ? robot_.base_link : robot_.link_index(robot_.imu_frame);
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

  // Per-joint buffers and the sensor ring (long enough for the largest delay).
  im.tau_cmd.assign(nj, 0.0);
  im.tau_latest.assign(nj, 0.0);
  im.qd_before.assign(nj, 0.0);
  im.qd_after.assign(nj, 0.0);
  const SensorNoise& sn = scenario_.sensors;
  const int max_delay = std::max({sn.encoder_delay_periods, sn.velocity_delay_periods, sn.torque_delay_periods,
                                  sn.imu_delay_periods, 0});
  Impl::Sample blank;
  blank.q.assign(nj, 0.0);
  blank.qd.assign(nj, 0.0);
  blank.tau.assign(nj, 0.0);
  im.ring.assign(static_cast<std::size_t>(max_delay) + 1, blank);
  im.torque_delay = scenario_.actuators.torque_delay_periods;
  im.tau_ring.assign(static_cast<std::size_t>(im.torque_delay) + 1, std::vector<double>(nj, 0.0));
  im.rng_encoder.reseed(scenario_.seed * 4 + 1);
  im.rng_velocity.reseed(scenario_.seed * 4 + 2);
  im.rng_torque.reseed(scenario_.seed * 4 + 3);
  im.rng_imu.reseed(scenario_.seed * 4 + 4);
}

}  // namespace comand::sim
