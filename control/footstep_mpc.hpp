#pragma once
// Layer 3: footstep MPC (paper section IV, Eq. 9-16).
//
// The robot is a foot-less LIPM at constant height z0. The state q̂ = [p_com, v_com] (x, y, world
// frame) evolves per stance phase as q̂[i+1] = A q̂[i] + B p_base[i] (Eq. 13); the first interval
// uses the remaining time of the current phase (Eq. 12). The decision variables are the next N
// footsteps p_base[1..N]. A reference plan (Eq. 14-15: midpoints m[i], footsteps p_des[i], CoM
// velocities v[i] from the joystick command) is tracked by the four-term cost of Eq. 16.
//
// Conventions and corrections of the printed equations (docs/footstep_mpc.md):
//  - Eq. 15 lateral offset read as d R(θ[i] + s(-1)^(i+1) π/2), so footsteps alternate sides.
//  - One footstep per phase of duration Δt, so the midpoint advances Δx = v_x Δt per phase
//    (the printed 2 v Δt would double the speed with this indexing; a test checks the choice).
//  - Cost sums run over the future phases i = 1..N; the footstep-difference term runs over
//    consecutive planned steps (i = 1..N-1). Its i = 0 term would equal the Q_p term of step 1
//    (p_des[0] = p_base[0]) and only stiffen the reaction to pushes.
// With a fixed phase duration the Hessian is constant: the least-squares solution operator
// K = (MᵀWM)⁻¹MᵀW is formed once in configure() from a QR factorisation of W^½M (better
// conditioned than the normal equations: the LIPM grows like e^(Δt/τ) per step), so a cycle
// costs one 2N x 8N matrix-vector product.
//
// Optional inequality constraints (all off by default; docs/walking.md, L3):
//  - friction (paper, after Eq. 16): |p_com − p_base[i]| ≤ μ z0 at the end of every planned phase
//    i = 1..N and (friction_at_touchdown, default) at its start, as the inscribed octagon (never
//    outside the circle). ‖p_com(t) − p_base‖² is convex in t on the LIPM, so both ends bound the
//    whole phase; the end alone lets a foot land arbitrarily far from the CoM. The current phase's
//    end does not depend on any footstep: it is only reported (constraint_flags[0]).
//  - leg crossing: in the heading frame θ[i], footstep i lies at least min_step_width_m on its own
//    side of footstep i−1.
//  - reach: |forward step| ≤ max_step_length_m and outward lateral step ≤ max_step_width_m.
// With any constraint on, the unconstrained solution is checked first; only if it violates a
// constraint is the QP solved (control/qp, warm-started). The QP is posed in z = R Pᵀ u (the QR
// factor of W^½M) where the Hessian is the identity: the Hessian in u has a condition number of
// ~1e7 (N = 5) to ~1e15 (N = 10), too large for a Cholesky factorisation.

#include <array>
#include <span>
#include <cstdint>

#include <Eigen/Core>

#include "control/lipm.hpp"
#include "control/qp/qp_problem.hpp"
#include "control/qp/qp_solver.hpp"

namespace comand::control {

inline constexpr int kMaxFootstepHorizon = 10;

enum class Support : std::uint8_t { kLeft, kRight };

// Other foot of a support phase.
[[nodiscard]] constexpr Support other(Support s) noexcept {
  return s == Support::kLeft ? Support::kRight : Support::kLeft;
}

struct FootstepMpcParams {
  double com_height_m = 0.48;  // z0
  double gravity_mps2 = 9.81;
  double step_duration_s = 0.4;     // Δt, duration of one single-support phase
  double half_step_width_m = 0.08;  // d: footsteps are 2d apart laterally
  int horizon = 5;                  // N future footsteps
  // Diagonal weights (x, y) of the four terms of Eq. 16.
  Eigen::Vector2d weight_com_midpoint{1.0, 1.0};      // Q_q
  Eigen::Vector2d weight_com_velocity{10.0, 10.0};    // Q_dq
  Eigen::Vector2d weight_footstep{1.0, 1.0};          // Q_p
  Eigen::Vector2d weight_footstep_delta{10.0, 10.0};  // Q_dp
  // Optional constraints (header comment). Defaults from the COMAN geometry (docs/walking.md).
  bool friction_constraint = false;   // |p_com − p_base| ≤ μ z0 at planned phase ends
  double friction_mu = 0.6;           // μ, a design margin (not the ground's true friction)
  bool friction_at_touchdown = true;  // also at the start of each planned phase (see header)
  bool crossing_constraint = false;   // feet never closer than min_step_width_m laterally
  double min_step_width_m = 0.11;     // sole width 0.10 m + 1 cm
  bool reach_constraint = false;      // step within the kinematic box below
  double max_step_length_m = 0.22;    // |forward/backward step| in the heading frame
  double max_step_width_m = 0.27;     // outward lateral distance between consecutive footsteps
};

// One cycle's input. Everything is in the world frame except the command (robot frame).
struct FootstepMpcInput {
  Eigen::Vector2d com_position_m = Eigen::Vector2d::Zero();
  Eigen::Vector2d com_velocity_mps = Eigen::Vector2d::Zero();
  Eigen::Vector2d stance_foot_m = Eigen::Vector2d::Zero();  // p_base[0]
  double heading_rad = 0.0;           // θ[0]: heading of the current phase (Eq. 14)
  Support support = Support::kRight;  // s = +1 in right support, -1 in left support
  double remaining_s = 0.4;           // time left in the current phase, (0, Δt]
  double command_vx_mps = 0.0;        // joystick, robot frame
  double command_vy_mps = 0.0;
  double command_wz_radps = 0.0;
};

// Outcome of the constraint handling of one solve (FootstepPlan::constraint_status).
enum class FootstepConstraintStatus : std::uint8_t {
  kOff,         // no constraint enabled: the unconstrained solution
  kInactive,    // the unconstrained solution satisfies every constraint
  kActive,      // it did not: the QP solution is used
  kInfeasible,  // the QP is infeasible (friction cannot be met): fallback plan, see below
  kQpFailed,    // the QP failed otherwise (iteration limit, numerical): the same fallback
  // Fallback: the QP without the friction rows (reach/crossing are always feasible); if that also
  // fails, or only friction is on, the unconstrained plan clamped step by step to reach/crossing.
};

[[nodiscard]] const char* to_string(FootstepConstraintStatus status) noexcept;

// Bits of FootstepPlan::constraint_flags[i]: constraints tight (slack < 1e-9 m) or violated at
// the returned plan, for phase/footstep i. Index 0: kFrictionEnd when the current phase ends
// outside the friction octagon (no footstep can change that; reported only).
struct FootstepConstraintFlag {
  static constexpr std::uint8_t kFrictionStart = 1;  // CoM at the start of phase i vs p_base[i]
  static constexpr std::uint8_t kFrictionEnd = 2;    // CoM at the end of phase i vs p_base[i]
  static constexpr std::uint8_t kCrossing = 4;       // lateral step i at min_step_width_m
  static constexpr std::uint8_t kReachLength = 8;    // forward step i at ±max_step_length_m
  static constexpr std::uint8_t kReachWidth = 16;    // lateral step i at max_step_width_m
};

struct FootstepPlan {
  int horizon = 0;
  // Index 0 is the current stance foot / phase; 1..horizon are planned.
  std::array<Eigen::Vector2d, kMaxFootstepHorizon + 1> footstep_m{};   // p_base[i]
  std::array<Eigen::Vector2d, kMaxFootstepHorizon + 1> reference_m{};  // p_des[i]
  std::array<Eigen::Vector2d, kMaxFootstepHorizon + 1> midpoint_m{};   // m[i]
  std::array<double, kMaxFootstepHorizon + 1> heading_rad{};           // θ[i]
  // Predicted CoM state [px, py, vx, vy] at the start of phase i (index 1 = end of current phase).
  std::array<Eigen::Vector4d, kMaxFootstepHorizon + 2> com_state{};
  double objective = 0.0;  // value of Eq. 16 at the returned footsteps
  // Constraint handling (telemetry). The plan is usable whatever the constraint status.
  FootstepConstraintStatus constraint_status = FootstepConstraintStatus::kOff;
  qp::QpStatus qp_status = qp::QpStatus::kOptimal;  // of the QP, when one was solved
  int qp_iterations = 0;                            // active-set changes (0 without a QP)
  std::array<std::uint8_t, kMaxFootstepHorizon + 1> constraint_flags{};  // FootstepConstraintFlag
  double constraint_violation_m = 0.0;  // largest violation of the returned plan (fallback only)
};

enum class FootstepMpcStatus : std::uint8_t { kOk, kInvalidInput, kNotConfigured };

class FootstepMpc {
 public:
  FootstepMpc() = default;
  // Validates the parameters and factors the constant Hessian. Throws std::invalid_argument
  // naming the parameter and its value. Not real-time safe.
  explicit FootstepMpc(const FootstepMpcParams& params) { configure(params); }
  void configure(const FootstepMpcParams& params);

  // Plans the next footsteps. Returns kOk with a usable plan also when a constraint could not be
  // met (plan.constraint_status says so). Real-time safe: no allocation.
  [[nodiscard]] FootstepMpcStatus solve(const FootstepMpcInput& input, FootstepPlan& plan) noexcept;

  [[nodiscard]] const FootstepMpcParams& params() const noexcept { return params_; }
  [[nodiscard]] bool configured() const noexcept { return configured_; }

  // Step timing adaptation: the objective of the unconstrained plan for this input (whose
  // remaining_s is a candidate time left in the current phase), plus violation_weight × the
  // squared distance of the first planned footstep outside the reach/crossing box
  // (max_step_length_m, min/max_step_width_m; whether or not those constraints are on). Changes
  // no state. Real-time safe.
  [[nodiscard]] double timing_cost(const FootstepMpcInput& input,
                                   double violation_weight) const noexcept;
  // The same for several candidate times at once (input.remaining_s is ignored): cost[k] for
  // remaining_s[k]; the reference plan is built once. Spans of equal length. Real-time safe.
  void timing_costs(const FootstepMpcInput& input, std::span<const double> remaining_s,
                    double violation_weight, std::span<double> cost) const noexcept;
  // Longest remaining_s solve() accepts: the step timing adaptation may lengthen a phase.
  [[nodiscard]] double max_remaining_s() const noexcept { return 2.0 * params_.step_duration_s; }

  // Fills the reference plan of Eq. 14-15 (θ, m, p_des for i = 0..N). Real-time safe.
  void reference(const FootstepMpcInput& input, FootstepPlan& plan) const noexcept;

 private:
  static constexpr int kMaxVars = 2 * kMaxFootstepHorizon;
  static constexpr int kMaxRows = 8 * kMaxFootstepHorizon;
  static constexpr int kMaxConstraintRows = 10 * kMaxFootstepHorizon;  // 8 friction + 2 step rows
  using Residual = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxRows, 1>;
  using Vars = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxVars, 1>;
  using Jac = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxRows, kMaxVars>;
  using Gain = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxVars, kMaxRows>;
  using Square = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxVars, kMaxVars>;
  using Sens = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 2 * kMaxFootstepHorizon + 2,
                             kMaxVars>;

  // The unconstrained plan for `in` over `remaining_s` with the reference plan `ref` (filled by
  // reference()): end-of-phase state q1, residual offset c, footsteps u, residual r = M u + c.
  // Returns the objective rᵀ W r.
  double unconstrained(const FootstepMpcInput& in, const FootstepPlan& ref, double remaining_s,
                       Eigen::Vector4d& q1, Residual& c, Vars& u, Residual& r) const noexcept;
  // Objective of the unconstrained plan plus the first-step box violation penalty.
  double timing_cost_with(const FootstepMpcInput& in, const FootstepPlan& ref, double remaining_s,
                          double violation_weight) const noexcept;
  // Residual offset c (r = M u + c) from the fixed data of one cycle.
  void residual_offset(const FootstepPlan& plan, const Eigen::Vector4d& first_state,
                       const FootstepMpcInput& input, Residual& c) const noexcept;

  // Sizes and fills the constant part of the constraint QP (configure()).
  void configure_constraints();
  [[nodiscard]] bool any_constraint() const noexcept {
    return params_.friction_constraint || params_.crossing_constraint || params_.reach_constraint;
  }
  // Side of footstep i relative to footstep i−1 (+1 left, −1 right) for the current support.
  [[nodiscard]] static double step_side(Support support, int i) noexcept;
  // Footsteps u -> plan.footstep_m[1..N], plan.com_state[2..N+1] (com_state[1] set).
  void propagate(const Vars& u, FootstepPlan& plan) const noexcept;
  // Flags tight/violated constraints of the plan; returns the largest violation of a constraint
  // that depends on the footsteps (m).
  [[nodiscard]] double check_constraints(const FootstepMpcInput& in,
                                         FootstepPlan& plan) const noexcept;
  // Builds the bounds and the heading-dependent rows of the QP for this cycle.
  void build_qp(const FootstepMpcInput& in, const FootstepPlan& plan) noexcept;
  // Shifts the warm-start active set by one phase after a support change.
  void shift_warm_start() noexcept;
  // Fallback: u clamped step by step to the reach/crossing box in the heading frames.
  void clamp_steps(const FootstepMpcInput& in, const FootstepPlan& plan, Vars& u) const noexcept;

  FootstepMpcParams params_{};
  bool configured_ = false;
  double tau_s_ = 0.0;
  Eigen::Matrix4d a_ = Eigen::Matrix4d::Identity();  // full-phase transition
  Eigen::Matrix<double, 4, 2> b_ = Eigen::Matrix<double, 4, 2>::Zero();
  Jac m_;                   // residual Jacobian (constant)
  Residual weights_;        // diagonal of W
  Gain solution_operator_;  // K: u = -K c
  // Per-cycle scratch.
  Residual c_;
  Residual r_;
  Vars u_;
  // Constraints (sized in configure; empty when all are off).
  double friction_radius_m_ = 0.0;  // μ z0 cos(π/8): the octagon's face distance
  int friction_phase_rows_ = 8;   // 4 two-sided rows per phase end (2 ends, or 1 without touchdown)
  int friction_rows_ = 0;         // friction_phase_rows_ per phase, or 0 when off
  int step_rows_ = 0;             // step_row_stride_ per footstep; QP rows: steps, then friction
  int step_row_stride_ = 0;       // rows per footstep: forward (reach), lateral (reach/crossing)
  int step_forward_offset_ = -1;  // row of the forward row within a footstep's rows, -1 if none
  int step_lateral_offset_ = -1;
  Sens position_sensitivity_;  // d p_com(start of phase k) / du, rows 2(k−1), k = 1..N+1
  Square to_z_;                // S = R Pᵀ: z = S u
  Square from_z_;              // T = P R⁻¹: u = T z
  qp::QpProblem qp_{qp::QpDimensions{}};
  qp::QpSolver qp_solver_{qp::QpDimensions{}};
  qp::QpSettings qp_settings_{};
  bool qp_solved_once_ = false;
  bool has_last_support_ = false;
  Support last_support_ = Support::kRight;
  std::array<qp::ActiveConstraint, kMaxConstraintRows> warm_scratch_{};
  Vars u_constrained_;
};

}  // namespace comand::control
