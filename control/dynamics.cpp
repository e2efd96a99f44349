#include "control/dynamics.hpp"

#include <algorithm>
#include <cmath>

namespace comand::control {

const char* to_string(DynamicsStatus status) noexcept {
  switch (status) {
    case DynamicsStatus::ok: return "ok";
    case DynamicsStatus::wrong_q_size: return "wrong_q_size";
    case DynamicsStatus::wrong_v_size: return "wrong_v_size";
    case DynamicsStatus::wrong_a_size: return "wrong_a_size";
    case DynamicsStatus::invalid_quaternion: return "invalid_quaternion";
    case DynamicsStatus::invalid_frame: return "invalid_frame";
    case DynamicsStatus::wrong_output_size: return "wrong_output_size";
    case DynamicsStatus::no_velocity: return "no_velocity";
    case DynamicsStatus::data_mismatch: return "data_mismatch";
  }
  return "unknown";
}

// The algorithms' window into Data's buffers.
struct DataAccess {
  static auto& l_m_i(Data& d) noexcept { return d.l_m_i_; }
  static auto& o_m_i(Data& d) noexcept { return d.o_m_i_; }
  static auto& o_m_f(Data& d) noexcept { return d.o_m_f_; }
  static auto& v(Data& d) noexcept { return d.v_; }
  static const auto& v(const Data& d) noexcept { return d.v_; }
  static auto& a_bias(Data& d) noexcept { return d.a_bias_; }
  static const auto& a_bias(const Data& d) noexcept { return d.a_bias_; }
  static auto& a(Data& d) noexcept { return d.a_; }
  static auto& v_rnea(Data& d) noexcept { return d.v_rnea_; }
  static auto& f(Data& d) noexcept { return d.f_; }
  static auto& y_crb(Data& d) noexcept { return d.y_crb_; }
  static auto& o_s(Data& d) noexcept { return d.o_s_; }
  static auto& subtree_mass(Data& d) noexcept { return d.subtree_mass_; }
  static auto& subtree_mass_com(Data& d) noexcept { return d.subtree_mass_com_; }
  static auto& mass_matrix(Data& d) noexcept { return d.mass_matrix_; }
  static auto& tau(Data& d) noexcept { return d.tau_; }
  static auto& nle(Data& d) noexcept { return d.nle_; }
  static auto& gravity(Data& d) noexcept { return d.gravity_; }
  static auto& zero_v(Data& d) noexcept { return d.zero_v_; }
  static auto& com(Data& d) noexcept { return d.com_; }
  static auto& com_velocity(Data& d) noexcept { return d.com_velocity_; }
  static auto& com_jacobian(Data& d) noexcept { return d.com_jacobian_; }
  static auto& centroidal_momentum(Data& d) noexcept { return d.centroidal_momentum_; }
  static bool& has_velocity(Data& d) noexcept { return d.has_velocity_; }
  // Data was built for a model of this shape.
  static bool fits(const Model& m, const Data& d) noexcept {
    return d.o_m_i_.size() == static_cast<std::size_t>(m.num_bodies()) &&
           d.o_m_f_.size() == static_cast<std::size_t>(m.num_frames()) && d.mass_matrix_.rows() == m.nv();
  }
};

namespace {

using A = DataAccess;
using VecRef = Eigen::Ref<const Eigen::VectorXd>;

std::size_t at(int i) noexcept { return static_cast<std::size_t>(i); }

// Base pose from q; false when the quaternion cannot be normalised.
bool base_placement(const VecRef& q, Se3& base) noexcept {
  const Eigen::Quaterniond quat(q(6), q(3), q(4), q(5));  // q stores x y z w
  const double norm = quat.norm();
  if (!std::isfinite(norm) || norm < 1e-12) return false;
  base.rotation = Eigen::Quaterniond(quat.coeffs() / norm).toRotationMatrix();
  base.translation = q.head<3>();
  return true;
}

// sin and cos of one angle in one libm call where the C library has it (GCC does not always merge
// the two calls itself).
void sin_cos(double x, double& s, double& c) noexcept {
#if defined(__GLIBC__)
  ::sincos(x, &s, &c);
#else
  s = std::sin(x);
  c = std::cos(x);
#endif
}

// r := r · (rotation by the angle with cosine c and sine s about coordinate axis K): with a, b the
// two other axes in cyclic order only columns a and b change (12 products instead of 27).
template <int K>
void rotate_columns(Matrix3& r, double c, double s) noexcept {
  constexpr int a = (K + 1) % 3;
  constexpr int b = (K + 2) % 3;
  const Vector3 ca = r.col(a);
  const Vector3 cb = r.col(b);
  r.col(a) = c * ca + s * cb;
  r.col(b) = c * cb - s * ca;
}

// A revolute joint about coordinate axis K turns two columns of the rotation: with the tree
// rotation T, oR_i = (oR_p T) R_K(q), so with T = I (the usual URDF case) the world rotation needs
// no 3 x 3 product at all.
template <int K>
void place_coordinate_axis_body(const Model& model, int body, double qi, const Se3& o_m_p, Se3& l_m_i,
                                Se3& o_m_i) noexcept {
  const Se3& tree = model.tree_placement(body);
  double s = 0.0;
  double c = 1.0;
  sin_cos(qi, s, c);
  l_m_i.rotation = tree.rotation;
  rotate_columns<K>(l_m_i.rotation, c, s);
  l_m_i.translation = tree.translation;
  o_m_i.translation = o_m_p.rotation * tree.translation + o_m_p.translation;
  if (model.tree_rotation_is_identity(body))
    o_m_i.rotation = o_m_p.rotation;
  else
    o_m_i.rotation = o_m_p.rotation * tree.rotation;
  rotate_columns<K>(o_m_i.rotation, c, s);
}

// Pose of body i in its parent and in the world.
void place_body(const Model& model, int body, double qi, const Se3& o_m_p, Se3& l_m_i, Se3& o_m_i) noexcept {
  switch (model.joint_kind(body)) {
    case JointKind::revolute_x: place_coordinate_axis_body<0>(model, body, qi, o_m_p, l_m_i, o_m_i); return;
    case JointKind::revolute_y: place_coordinate_axis_body<1>(model, body, qi, o_m_p, l_m_i, o_m_i); return;
    case JointKind::revolute_z: place_coordinate_axis_body<2>(model, body, qi, o_m_p, l_m_i, o_m_i); return;
    default: break;
  }
  const Se3& tree = model.tree_placement(body);
  if (model.joint_kind(body) == JointKind::prismatic)
    l_m_i = Se3{tree.rotation, tree.translation + tree.rotation * (model.subspace(body).head<3>() * qi)};
  else
    l_m_i = Se3{tree.rotation * axis_rotation(model.subspace(body).tail<3>(), qi), tree.translation};
  o_m_i = o_m_p * l_m_i;
}

DynamicsStatus check_q(const Model& model, const VecRef& q) noexcept {
  if (q.size() != model.nq()) return DynamicsStatus::wrong_q_size;
  return DynamicsStatus::ok;
}

// Placements of bodies and (with_frames) frames (a frame on its body's origin is a copy, no product).
DynamicsStatus placements(const Model& model, Data& data, const VecRef& q, bool with_frames = true) noexcept {
  if (!A::fits(model, data)) return DynamicsStatus::data_mismatch;
  if (const DynamicsStatus s = check_q(model, q); s != DynamicsStatus::ok) return s;
  auto& l_m_i = A::l_m_i(data);
  auto& o_m_i = A::o_m_i(data);
  if (!base_placement(q, o_m_i[0])) return DynamicsStatus::invalid_quaternion;
  l_m_i[0] = o_m_i[0];
  const int nb = model.num_bodies();
  for (int i = 1; i < nb; ++i) {
    place_body(model, i, q(7 + i - 1), o_m_i[at(model.parent(i))], l_m_i[at(i)], o_m_i[at(i)]);
  }
  if (!with_frames) return DynamicsStatus::ok;
  auto& o_m_f = A::o_m_f(data);
  for (int f = 0; f < model.num_frames(); ++f) {
    const FrameInfo& fr = model.frames()[at(f)];
    o_m_f[at(f)] = model.frame_is_body_frame(f) ? o_m_i[at(fr.body)] : o_m_i[at(fr.body)] * fr.placement;
  }
  return DynamicsStatus::ok;
}

// Recursive Newton-Euler with l_m_i already computed; gravity scaled by gravity_scale (0 or 1).
void rnea_passes(const Model& model, Data& data, const VecRef& v, const VecRef& a, bool with_gravity,
                 Eigen::VectorXd& tau_out) noexcept {
  auto& l_m_i = A::l_m_i(data);
  auto& o_m_i = A::o_m_i(data);
  auto& vel = A::v_rnea(data);
  auto& acc = A::a(data);
  auto& f = A::f(data);
  const int nb = model.num_bodies();
  vel[0] = v.head<6>();
  acc[0] = a.head<6>();
  if (with_gravity) acc[0].head<3>() -= o_m_i[0].rotation.transpose() * model.gravity();
  f[0] = model.rigid_inertia(0) * acc[0] + force_cross(vel[0], model.rigid_inertia(0) * vel[0]);
  for (int i = 1; i < nb; ++i) {
    const std::size_t k = at(i);
    const std::size_t p = at(model.parent(i));
    const Vector6& s = model.subspace(i);
    const Vector6 vj = s * v(6 + i - 1);
    vel[k] = motion_act_inv(l_m_i[k], vel[p]) + vj;
    acc[k] = motion_act_inv(l_m_i[k], acc[p]) + s * a(6 + i - 1) + motion_cross(vel[k], vj);
    const RigidInertia& y = model.rigid_inertia(i);
    f[k] = y * acc[k] + force_cross(vel[k], y * vel[k]);
  }
  for (int i = nb - 1; i >= 1; --i) {
    const std::size_t k = at(i);
    tau_out(6 + i - 1) = model.subspace(i).dot(f[k]);
    f[at(model.parent(i))] += force_act(l_m_i[k], f[k]);
  }
  tau_out.head<6>() = f[0];
}

// Body velocities and velocity-product accelerations (zero q̈, no gravity) from l_m_i.
void velocity_pass(const Model& model, Data& data, const VecRef& v, Data::Vector6Vector& vel,
                   Data::Vector6Vector& bias) noexcept {
  const auto& l_m_i = A::l_m_i(data);
  vel[0] = v.head<6>();
  bias[0].setZero();
  for (int i = 1; i < model.num_bodies(); ++i) {
    const std::size_t k = at(i);
    const std::size_t p = at(model.parent(i));
    const Vector6 vj = model.subspace(i) * v(6 + i - 1);
    vel[k] = motion_act_inv(l_m_i[k], vel[p]) + vj;
    bias[k] = motion_act_inv(l_m_i[k], bias[p]) + motion_cross(vel[k], vj);
  }
}

DynamicsStatus check_qv(const Model& model, const VecRef& q, const VecRef& v) noexcept {
  if (q.size() != model.nq()) return DynamicsStatus::wrong_q_size;
  if (v.size() != model.nv()) return DynamicsStatus::wrong_v_size;
  return DynamicsStatus::ok;
}

}  // namespace

DynamicsStatus forward_kinematics(const Model& model, Data& data, const VecRef& q) noexcept {
  const DynamicsStatus s = placements(model, data, q);
  A::has_velocity(data) = false;
  return s;
}

DynamicsStatus forward_kinematics(const Model& model, Data& data, const VecRef& q, const VecRef& v) noexcept {
  A::has_velocity(data) = false;
  if (const DynamicsStatus s = check_qv(model, q, v); s != DynamicsStatus::ok) return s;
  if (const DynamicsStatus s = placements(model, data, q); s != DynamicsStatus::ok) return s;
  velocity_pass(model, data, v, A::v(data), A::a_bias(data));
  A::has_velocity(data) = true;
  return DynamicsStatus::ok;
}

DynamicsStatus frame_jacobian(const Model& model, const Data& data, int frame, ReferenceFrame rf,
                              Eigen::Ref<Matrix6X> jacobian) noexcept {
  if (!A::fits(model, data)) return DynamicsStatus::data_mismatch;
  if (frame < 0 || frame >= model.num_frames()) return DynamicsStatus::invalid_frame;
  if (jacobian.cols() != model.nv()) return DynamicsStatus::wrong_output_size;
  const Se3& o_m_f = data.frame_placement(frame);
  const Vector3& p = o_m_f.translation;
  jacobian.setZero();
  for (int i = model.frame(frame).body; i > 0; i = model.parent(i)) {
    const Se3& o_m_i = data.body_placement(i);
    const Vector6& s = model.subspace(i);
    const Vector3 w = o_m_i.rotation * s.tail<3>();
    auto col = jacobian.col(6 + i - 1);
    col.head<3>() = o_m_i.rotation * s.head<3>() + w.cross(p - o_m_i.translation);
    col.tail<3>() = w;
  }
  const Se3& base = data.body_placement(0);
  const Vector3 r = p - base.translation;
  for (int c = 0; c < 3; ++c) {
    jacobian.block<3, 1>(0, c) = base.rotation.col(c);
    jacobian.block<3, 1>(0, 3 + c) = base.rotation.col(c).cross(r);
    jacobian.block<3, 1>(3, 3 + c) = base.rotation.col(c);
  }
  if (rf == ReferenceFrame::local) {
    const Matrix3 rt = o_m_f.rotation.transpose();
    for (int c = 0; c < model.nv(); ++c) {
      jacobian.block<3, 1>(0, c) = rt * jacobian.block<3, 1>(0, c);
      jacobian.block<3, 1>(3, c) = rt * jacobian.block<3, 1>(3, c);
    }
  }
  return DynamicsStatus::ok;
}

DynamicsStatus frame_velocity(const Model& model, const Data& data, int frame, ReferenceFrame rf,
                              Vector6& velocity) noexcept {
  if (!A::fits(model, data)) return DynamicsStatus::data_mismatch;
  if (frame < 0 || frame >= model.num_frames()) return DynamicsStatus::invalid_frame;
  if (!data.has_velocity()) return DynamicsStatus::no_velocity;
  const FrameInfo& fr = model.frame(frame);
  const Vector6 vb = A::v(data)[at(fr.body)];
  const Vector3& r = fr.placement.translation;
  const Vector3 lin = vb.head<3>() + vb.tail<3>().cross(r);  // body axes, at the frame origin
  const Matrix3& rb = data.body_placement(fr.body).rotation;
  if (rf == ReferenceFrame::local_world_aligned) {
    velocity.head<3>() = rb * lin;
    velocity.tail<3>() = rb * vb.tail<3>();
  } else {
    const Matrix3& rf_b = fr.placement.rotation;
    velocity.head<3>() = rf_b.transpose() * lin;
    velocity.tail<3>() = rf_b.transpose() * vb.tail<3>();
  }
  return DynamicsStatus::ok;
}

DynamicsStatus frame_jdot_qdot(const Model& model, const Data& data, int frame, Vector6& jdot_qdot) noexcept {
  if (!A::fits(model, data)) return DynamicsStatus::data_mismatch;
  if (frame < 0 || frame >= model.num_frames()) return DynamicsStatus::invalid_frame;
  if (!data.has_velocity()) return DynamicsStatus::no_velocity;
  const FrameInfo& fr = model.frame(frame);
  const Vector6& vb = A::v(data)[at(fr.body)];
  const Vector6& ab = A::a_bias(data)[at(fr.body)];
  const Vector3& r = fr.placement.translation;
  const Vector3 w = vb.tail<3>();
  const Vector3 v_r = vb.head<3>() + w.cross(r);
  const Vector3 a_r = ab.head<3>() + ab.tail<3>().cross(r);
  const Matrix3& rb = data.body_placement(fr.body).rotation;
  jdot_qdot.head<3>() = rb * (a_r + w.cross(v_r));  // classical = spatial + w x v
  jdot_qdot.tail<3>() = rb * ab.tail<3>();
  return DynamicsStatus::ok;
}

namespace {

// Subtree masses and mass-weighted CoMs (world), total CoM, and CoM velocity when available.
void com_terms(const Model& model, Data& data) noexcept {
  auto& ms = A::subtree_mass(data);
  auto& mc = A::subtree_mass_com(data);
  const int nb = model.num_bodies();
  Vector3 vcom = Vector3::Zero();
  const bool with_v = data.has_velocity();
  for (int i = 0; i < nb; ++i) {
    const Se3& o = data.body_placement(i);
    const double m = model.body_mass(i);
    ms[at(i)] = m;
    mc[at(i)] = m * o.act(model.body_com(i));
    if (with_v) {
      const Vector6& vb = A::v(data)[at(i)];
      vcom += m * (o.rotation * (vb.head<3>() + vb.tail<3>().cross(model.body_com(i))));
    }
  }
  for (int i = nb - 1; i >= 1; --i) {
    ms[at(model.parent(i))] += ms[at(i)];
    mc[at(model.parent(i))] += mc[at(i)];
  }
  A::com(data) = mc[0] / ms[0];
  A::com_velocity(data) = with_v ? Vector3(vcom / ms[0]) : Vector3::Zero();
}

}  // namespace

DynamicsStatus center_of_mass(const Model& model, Data& data) noexcept {
  if (!A::fits(model, data)) return DynamicsStatus::data_mismatch;
  com_terms(model, data);
  return DynamicsStatus::ok;
}

DynamicsStatus com_jacobian(const Model& model, Data& data) noexcept {
  if (!A::fits(model, data)) return DynamicsStatus::data_mismatch;
  com_terms(model, data);
  const auto& ms = A::subtree_mass(data);
  const auto& mc = A::subtree_mass_com(data);
  auto& j = A::com_jacobian(data);
  const double inv_m = 1.0 / ms[0];
  for (int i = 1; i < model.num_bodies(); ++i) {
    const Se3& o = data.body_placement(i);
    const Vector6& s = model.subspace(i);
    const Vector3 w = o.rotation * s.tail<3>();
    j.col(6 + i - 1) =
        inv_m * (ms[at(i)] * (o.rotation * s.head<3>()) + w.cross(mc[at(i)] - ms[at(i)] * o.translation));
  }
  const Se3& base = data.body_placement(0);
  const Vector3 r = A::com(data) - base.translation;
  for (int c = 0; c < 3; ++c) {
    j.col(c) = base.rotation.col(c);
    j.col(3 + c) = base.rotation.col(c).cross(r);
  }
  return DynamicsStatus::ok;
}

namespace {

// Y (given in the frame of body c) expressed in its parent's frame, for a joint about coordinate
// axis K with the identity tree rotation: l_m_c = (R_K(q), t) with c = cos q, s = sin q. The
// rotation turns only the a-b plane (a, b the other two axes in cyclic order), so R I Rᵀ costs ~12
// products instead of ~45; the shift by t is RigidInertia::act's (the result is exactly symmetric).
template <int K>
void add_coordinate_axis_act(const RigidInertia& y, double c, double s, const Vector3& t, RigidInertia& out) noexcept {
  constexpr int a = (K + 1) % 3;
  constexpr int b = (K + 2) % 3;
  const Matrix3& in = y.rotational;
  Vector3 h;
  h(K) = y.first_moment(K);
  h(a) = c * y.first_moment(a) - s * y.first_moment(b);
  h(b) = s * y.first_moment(a) + c * y.first_moment(b);
  const double cc = c * c;
  const double ss = s * s;
  const double cs = c * s;
  Matrix3 ri;  // R I Rᵀ (upper triangle)
  ri(K, K) = in(K, K);
  ri(std::min(K, a), std::max(K, a)) = c * in(K, a) - s * in(K, b);
  ri(std::min(K, b), std::max(K, b)) = s * in(K, a) + c * in(K, b);
  ri(a, a) = cc * in(a, a) - 2.0 * cs * in(a, b) + ss * in(b, b);
  ri(b, b) = ss * in(a, a) + 2.0 * cs * in(a, b) + cc * in(b, b);
  ri(std::min(a, b), std::max(a, b)) = cs * (in(a, a) - in(b, b)) + (cc - ss) * in(a, b);
  const Vector3 mt = y.mass * t;
  const Vector3 k2 = 2.0 * h + mt;
  const double diag = t.dot(k2);
  out.mass += y.mass;
  out.first_moment += h + mt;
  for (int col = 0; col < 3; ++col) {
    for (int row = 0; row <= col; ++row) {
      double v = ri(row, col) - h(row) * t(col) - t(row) * (h(col) + mt(col));
      if (row == col) v += diag;
      out.rotational(row, col) += v;
      if (row != col) out.rotational(col, row) += v;
    }
  }
}

// Y S for S = [0; e_K] (revolute joint about coordinate axis K): [e_K x h; I e_K].
template <int K>
void coordinate_axis_force(const RigidInertia& y, Vector6& f) noexcept {
  constexpr int a = (K + 1) % 3;
  constexpr int b = (K + 2) % 3;
  f(K) = 0.0;
  f(a) = -y.first_moment(b);
  f(b) = y.first_moment(a);
  f.tail<3>() = y.rotational.col(K);
}

// CRBA with the body placements already computed. Composite inertias Y_i are accumulated in each
// body's own frame (Featherstone's CRBA): adding a child about a coordinate axis turns only one
// plane of its inertia (act_coordinate_axis), and the joint force F_i = Y_i S_i is then a column of
// Y_i. F_i and the joint subspaces S_i are expressed in world axes about the base origin (the world
// placements with the base position subtracted: nothing depends on the distance from the world
// origin), so M(i, j) = S_iᵀ F_j for every descendant j of i: with depth-first numbering the
// descendants of i are the contiguous bodies j > i whose parent is ≥ i, so each row is one forward
// scan (no walk up the ancestor chains). Each value is written to both triangles; the entries of
// pairs that are not ancestor and descendant keep the zero of Data's constructor. The base block is
// the base's composite in base axes, the base rows the forces F_i rotated into base axes (the base
// twist is in the base frame).
void crba_passes(const Model& model, Data& data) noexcept {
  auto& y = A::y_crb(data);
  auto& js = A::o_s(data);
  auto& force = A::f(data);
  const auto& l_m_i = A::l_m_i(data);
  auto& m = A::mass_matrix(data);
  const int nb = model.num_bodies();
  const Se3& base = data.body_placement(0);
  const Matrix3& r0 = base.rotation;
  y[0] = model.rigid_inertia(0);
  for (int i = 1; i < nb; ++i) {
    const std::size_t k = at(i);
    const Se3& o = data.body_placement(i);
    y[k] = model.rigid_inertia(i);
    const JointKind kind = model.joint_kind(i);
    const Vector3 p = o.translation - base.translation;
    if (kind <= JointKind::revolute_z) {  // [p x w; w] with w the rotation's column k
      const Vector3 w = o.rotation.col(static_cast<int>(kind));
      js[k].head<3>() = p.cross(w);
      js[k].tail<3>() = w;
    } else {
      js[k] = motion_act(Se3{o.rotation, p}, model.subspace(i));
    }
  }
  const Matrix3 r0t = r0.transpose();
  for (int i = nb - 1; i >= 1; --i) {
    const std::size_t k = at(i);
    const int col = 6 + i - 1;
    const Se3& o = data.body_placement(i);
    const RigidInertia& yi = y[k];
    const JointKind kind = model.joint_kind(i);
    const bool axis = kind <= JointKind::revolute_z;
    const int ax = static_cast<int>(kind);
    Vector6 local;  // F_i = Y_i S_i in the body frame
    switch (kind) {
      case JointKind::revolute_x: coordinate_axis_force<0>(yi, local); break;
      case JointKind::revolute_y: coordinate_axis_force<1>(yi, local); break;
      case JointKind::revolute_z: coordinate_axis_force<2>(yi, local); break;
      default: local = yi * model.subspace(i); break;
    }
    m(col, col) = axis ? yi.rotational(ax, ax) : model.subspace(i).dot(local);
    Vector6& f = force[k];  // world axes, about the base origin
    f.head<3>() = o.rotation * local.head<3>();
    f.tail<3>() = o.rotation * local.tail<3>() + (o.translation - base.translation).cross(f.head<3>());
    const Vector6& si = js[k];
    for (int j = i + 1; j < nb && model.parent(j) >= i; ++j) {
      const double value = si.dot(force[at(j)]);
      m(col, 6 + j - 1) = value;
      m(6 + j - 1, col) = value;
    }
    Vector6 base_force;  // the same force in base axes (same origin)
    base_force.head<3>() = r0t * f.head<3>();
    base_force.tail<3>() = r0t * f.tail<3>();
    m.block<6, 1>(0, col) = base_force;
    m.block<1, 6>(col, 0) = base_force.transpose();
    const Se3& lm = l_m_i[k];
    const std::size_t parent = at(model.parent(i));
    if (axis && model.tree_rotation_is_identity(i)) {
      // l_m_i.rotation = R_k(q): (a, a) holds cos q and (b, a) sin q (a, b = k + 1, k + 2 mod 3).
      switch (kind) {
        case JointKind::revolute_x: add_coordinate_axis_act<0>(yi, lm.rotation(1, 1), lm.rotation(2, 1), lm.translation, y[parent]); break;
        case JointKind::revolute_y: add_coordinate_axis_act<1>(yi, lm.rotation(2, 2), lm.rotation(0, 2), lm.translation, y[parent]); break;
        default: add_coordinate_axis_act<2>(yi, lm.rotation(0, 0), lm.rotation(1, 0), lm.translation, y[parent]); break;
      }
    } else {
      y[parent] += yi.act(lm);
    }
  }
  m.topLeftCorner<6, 6>() = y[0].matrix();
}

// g(q) from the subtree masses and mass-weighted CoMs of com_terms: the gravity wrench on the
// subtree of body i at the world origin is [−m_i g₀; −(m c)_i × g₀] and g_i = oS_iᵀ of it.
void gravity_from_com_terms(const Model& model, Data& data, Eigen::VectorXd& out) noexcept {
  const auto& ms = A::subtree_mass(data);
  const auto& mc = A::subtree_mass_com(data);
  const Vector3& g0 = model.gravity();
  for (int i = 1; i < model.num_bodies(); ++i) {
    const std::size_t k = at(i);
    const Se3& o = data.body_placement(i);
    const Vector6& s = model.subspace(i);
    const Vector3 w = o.rotation * s.tail<3>();
    const Vector3 lin = o.rotation * s.head<3>() + o.translation.cross(w);
    out(6 + i - 1) = -ms[k] * lin.dot(g0) - w.dot(mc[k].cross(g0));
  }
  Vector6 wrench;
  wrench.head<3>() = -ms[0] * g0;
  wrench.tail<3>() = -mc[0].cross(g0);
  out.head<6>() = force_act_inv(data.body_placement(0), wrench);
}

// C(q, v) v from the body velocities and bias accelerations of forward_kinematics with v (the
// RNEA backward pass only), plus the gravity vector already in `gravity`.
void velocity_effects(const Model& model, Data& data, const Data::Vector6Vector& vel,
                      const Data::Vector6Vector& bias, const Eigen::VectorXd& gravity,
                      Eigen::VectorXd& out) noexcept {
  const auto& l_m_i = A::l_m_i(data);
  auto& f = A::f(data);
  const int nb = model.num_bodies();
  for (int i = 0; i < nb; ++i) {
    const std::size_t k = at(i);
    const RigidInertia& y = model.rigid_inertia(i);
    f[k] = y * bias[k] + force_cross(vel[k], y * vel[k]);
  }
  for (int i = nb - 1; i >= 1; --i) {
    const std::size_t k = at(i);
    out(6 + i - 1) = model.subspace(i).dot(f[k]) + gravity(6 + i - 1);
    f[at(model.parent(i))] += force_act(l_m_i[k], f[k]);
  }
  out.head<6>() = f[0] + gravity.head<6>();
}

// Centroidal momentum from the body velocities and com_terms' CoM.
void momentum_terms(const Model& model, Data& data) noexcept {
  Vector6 total = Vector6::Zero();  // world axes, about the world origin
  for (int i = 0; i < model.num_bodies(); ++i)
    total += force_act(data.body_placement(i), model.rigid_inertia(i) * A::v(data)[at(i)]);
  Vector6& h = A::centroidal_momentum(data);
  h.head<3>() = total.head<3>();
  h.tail<3>() = total.tail<3>() - A::com(data).cross(total.head<3>());
}

}  // namespace

DynamicsStatus com_jdot_qdot(const Model& model, const Data& data, Vector3& jdot_qdot) noexcept {
  if (!A::fits(model, data)) return DynamicsStatus::data_mismatch;
  if (!data.has_velocity()) return DynamicsStatus::no_velocity;
  Vector3 sum = Vector3::Zero();
  for (int i = 0; i < model.num_bodies(); ++i) {
    const Vector6& vb = A::v(data)[at(i)];
    const Vector6& ab = A::a_bias(data)[at(i)];
    const Vector3& c = model.body_com(i);
    const Vector3 w = vb.tail<3>();
    const Vector3 v_c = vb.head<3>() + w.cross(c);
    sum += model.body_mass(i) * (data.body_placement(i).rotation * (ab.head<3>() + ab.tail<3>().cross(c) + w.cross(v_c)));
  }
  jdot_qdot = sum / model.total_mass();
  return DynamicsStatus::ok;
}

DynamicsStatus crba(const Model& model, Data& data, const VecRef& q) noexcept {
  if (const DynamicsStatus s = placements(model, data, q, false); s != DynamicsStatus::ok) return s;
  A::has_velocity(data) = false;
  crba_passes(model, data);
  return DynamicsStatus::ok;
}

DynamicsStatus rnea(const Model& model, Data& data, const VecRef& q, const VecRef& v, const VecRef& a) noexcept {
  if (const DynamicsStatus s = check_qv(model, q, v); s != DynamicsStatus::ok) return s;
  if (a.size() != model.nv()) return DynamicsStatus::wrong_a_size;
  if (const DynamicsStatus s = placements(model, data, q, false); s != DynamicsStatus::ok) return s;
  A::has_velocity(data) = false;
  rnea_passes(model, data, v, a, true, A::tau(data));
  return DynamicsStatus::ok;
}

DynamicsStatus nonlinear_effects(const Model& model, Data& data, const VecRef& q, const VecRef& v) noexcept {
  if (const DynamicsStatus s = check_qv(model, q, v); s != DynamicsStatus::ok) return s;
  if (const DynamicsStatus s = placements(model, data, q, false); s != DynamicsStatus::ok) return s;
  A::has_velocity(data) = false;
  // The same arithmetic as compute_all_terms (bit-identical h): gravity pass + velocity terms.
  com_terms(model, data);
  gravity_from_com_terms(model, data, A::gravity(data));
  velocity_pass(model, data, v, A::v_rnea(data), A::a(data));
  velocity_effects(model, data, A::v_rnea(data), A::a(data), A::gravity(data), A::nle(data));
  return DynamicsStatus::ok;
}

DynamicsStatus generalized_gravity(const Model& model, Data& data, const VecRef& q) noexcept {
  if (const DynamicsStatus s = placements(model, data, q, false); s != DynamicsStatus::ok) return s;
  A::has_velocity(data) = false;
  com_terms(model, data);
  gravity_from_com_terms(model, data, A::gravity(data));
  return DynamicsStatus::ok;
}

DynamicsStatus centroidal_momentum(const Model& model, Data& data) noexcept {
  if (!A::fits(model, data)) return DynamicsStatus::data_mismatch;
  if (!data.has_velocity()) return DynamicsStatus::no_velocity;
  com_terms(model, data);
  momentum_terms(model, data);
  return DynamicsStatus::ok;
}

DynamicsStatus compute_all_terms(const Model& model, Data& data, const VecRef& q, const VecRef& v) noexcept {
  if (const DynamicsStatus s = forward_kinematics(model, data, q, v); s != DynamicsStatus::ok) return s;
  (void)com_jacobian(model, data);  // also the subtree masses / CoMs used by the gravity pass
  crba_passes(model, data);
  gravity_from_com_terms(model, data, A::gravity(data));
  velocity_effects(model, data, A::v(data), A::a_bias(data), A::gravity(data), A::nle(data));
  momentum_terms(model, data);
  return DynamicsStatus::ok;
}

DynamicsStatus integrate(const Model& model, const VecRef& q, const VecRef& v, double dt_s,
                         Eigen::Ref<Eigen::VectorXd> q_out) noexcept {
  if (const DynamicsStatus s = check_qv(model, q, v); s != DynamicsStatus::ok) return s;
  if (q_out.size() != model.nq()) return DynamicsStatus::wrong_output_size;
  Se3 base;
  if (!base_placement(q, base)) return DynamicsStatus::invalid_quaternion;
  const Se3 moved = base * exp6(Vector6(v.head<6>() * dt_s));
  const Eigen::Quaterniond quat(moved.rotation);
  const int n = model.num_joints();
  for (int j = 0; j < n; ++j) q_out(7 + j) = q(7 + j) + v(6 + j) * dt_s;  // before head writes: q may alias
  q_out.head<3>() = moved.translation;
  q_out.segment<4>(3) = quat.normalized().coeffs();
  return DynamicsStatus::ok;
}

DynamicsStatus difference(const Model& model, const VecRef& q0, const VecRef& q1,
                          Eigen::Ref<Eigen::VectorXd> v_out) noexcept {
  if (q0.size() != model.nq() || q1.size() != model.nq()) return DynamicsStatus::wrong_q_size;
  if (v_out.size() != model.nv()) return DynamicsStatus::wrong_output_size;
  Se3 b0;
  Se3 b1;
  if (!base_placement(q0, b0) || !base_placement(q1, b1)) return DynamicsStatus::invalid_quaternion;
  v_out.head<6>() = log6(b0.inverse() * b1);
  v_out.tail(model.num_joints()) = q1.tail(model.num_joints()) - q0.tail(model.num_joints());
  return DynamicsStatus::ok;
}

}  // namespace comand::control
