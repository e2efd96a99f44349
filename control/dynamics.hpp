#pragma once
// Rigid-body algorithms on Model/Data (control/model.hpp): kinematics, frame Jacobians and J̇q̇,
// centre of mass, CRBA, RNEA, centroidal momentum, configuration integration on the manifold.
// Every function here is noexcept and allocation-free (real-time safe). They check sizes and the
// base quaternion and return a status; on failure Data is left unchanged or partially updated and
// must not be used. The base quaternion is normalised internally (any finite non-zero norm);
// a zero or non-finite quaternion is `invalid_quaternion`. Conventions: docs/model.md.
// crba, rnea, nonlinear_effects and generalized_gravity update the body placements but not the frame
// placements (as in Pinocchio): frame_jacobian and frame_placement need forward_kinematics or
// compute_all_terms.

#include "control/model.hpp"

#include <cstdint>

namespace comand::control {

enum class DynamicsStatus : std::uint8_t {
  ok,
  wrong_q_size,        // q.size() != nq
  wrong_v_size,        // v.size() != nv
  wrong_a_size,        // a.size() != nv
  invalid_quaternion,  // base quaternion zero or not finite
  invalid_frame,       // frame index out of range
  wrong_output_size,   // caller's output buffer has the wrong shape
  no_velocity,         // needs forward_kinematics with v first
  data_mismatch,       // Data was built for a different model
};

[[nodiscard]] const char* to_string(DynamicsStatus status) noexcept;

// Frame in which a frame Jacobian / velocity is expressed. Both have the frame origin as reference
// point: `local` uses the frame's axes, `local_world_aligned` the world axes.
enum class ReferenceFrame : std::uint8_t { local, local_world_aligned };

// Body and frame placements. With v also body velocities and the velocity-product (bias)
// accelerations needed by frame_jdot_qdot.
[[nodiscard]] DynamicsStatus forward_kinematics(const Model& model, Data& data,
                                                const Eigen::Ref<const Eigen::VectorXd>& q) noexcept;
[[nodiscard]] DynamicsStatus forward_kinematics(const Model& model, Data& data,
                                                const Eigen::Ref<const Eigen::VectorXd>& q,
                                                const Eigen::Ref<const Eigen::VectorXd>& v) noexcept;

// 6 x nv Jacobian of a frame (rows: linear then angular) so that [v_origin; omega] = J v.
// Uses the placements of the last forward_kinematics.
[[nodiscard]] DynamicsStatus frame_jacobian(const Model& model, const Data& data, int frame, ReferenceFrame rf,
                                            Eigen::Ref<Matrix6X> jacobian) noexcept;

// Velocity [v_origin; omega] of a frame (after forward_kinematics with v).
[[nodiscard]] DynamicsStatus frame_velocity(const Model& model, const Data& data, int frame, ReferenceFrame rf,
                                            Vector6& velocity) noexcept;

// Classical acceleration of the frame origin and angular acceleration at zero generalized
// acceleration, world axes: [p̈; ω̇] = J q̈ + J̇q̇ with J the local_world_aligned Jacobian
// (after forward_kinematics with v).
[[nodiscard]] DynamicsStatus frame_jdot_qdot(const Model& model, const Data& data, int frame,
                                             Vector6& jdot_qdot) noexcept;

// Centre of mass (world) from the last forward_kinematics, and its velocity when that had v.
[[nodiscard]] DynamicsStatus center_of_mass(const Model& model, Data& data) noexcept;
// CoM and its 3 x nv Jacobian (world axes) from the last forward_kinematics.
[[nodiscard]] DynamicsStatus com_jacobian(const Model& model, Data& data) noexcept;

// CoM acceleration at zero generalized acceleration, world: p̈_com = J_com q̈ + J̇_com q̇ (after
// forward_kinematics with v).
[[nodiscard]] DynamicsStatus com_jdot_qdot(const Model& model, const Data& data, Vector3& jdot_qdot) noexcept;

// Joint-space mass matrix M(q), full symmetric, into data.mass_matrix() (also updates body placements).
[[nodiscard]] DynamicsStatus crba(const Model& model, Data& data, const Eigen::Ref<const Eigen::VectorXd>& q) noexcept;

// Inverse dynamics τ = M(q) a + h(q, v) (gravity included) into data.tau(); base rows are the
// wrench on the base in the base frame.
[[nodiscard]] DynamicsStatus rnea(const Model& model, Data& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                                  const Eigen::Ref<const Eigen::VectorXd>& v,
                                  const Eigen::Ref<const Eigen::VectorXd>& a) noexcept;
// h(q, v) = C(q, v) v + g(q) into data.nonlinear_effects() (also updates g(q) and the CoM).
[[nodiscard]] DynamicsStatus nonlinear_effects(const Model& model, Data& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                                               const Eigen::Ref<const Eigen::VectorXd>& v) noexcept;
// g(q) into data.generalized_gravity() (also updates the CoM): a dedicated pass on subtree masses
// and CoMs, no RNEA.
[[nodiscard]] DynamicsStatus generalized_gravity(const Model& model, Data& data,
                                                 const Eigen::Ref<const Eigen::VectorXd>& q) noexcept;

// [linear momentum (kg m/s); angular momentum about the CoM (kg m^2/s)], world axes, from the last
// forward_kinematics with v. Also updates the CoM.
[[nodiscard]] DynamicsStatus centroidal_momentum(const Model& model, Data& data) noexcept;

// Everything a control cycle needs at one state: forward_kinematics(q, v), CoM, CoM velocity and
// Jacobian, M, h, g, centroidal momentum.
[[nodiscard]] DynamicsStatus compute_all_terms(const Model& model, Data& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                                               const Eigen::Ref<const Eigen::VectorXd>& v) noexcept;

// q_out = q ⊕ v dt: the base moves along exp6 of the constant base-frame twist v dt (SE(3)), joints
// by v dt. q_out may alias q. The output quaternion is unit.
[[nodiscard]] DynamicsStatus integrate(const Model& model, const Eigen::Ref<const Eigen::VectorXd>& q,
                                       const Eigen::Ref<const Eigen::VectorXd>& v, double dt_s,
                                       Eigen::Ref<Eigen::VectorXd> q_out) noexcept;
// v_out = q1 ⊖ q0, the velocity with integrate(q0, v_out, 1) = q1 (base twist in the q0 base frame).
[[nodiscard]] DynamicsStatus difference(const Model& model, const Eigen::Ref<const Eigen::VectorXd>& q0,
                                        const Eigen::Ref<const Eigen::VectorXd>& q1,
                                        Eigen::Ref<Eigen::VectorXd> v_out) noexcept;

}  // namespace comand::control
