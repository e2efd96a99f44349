#include "control/footstep_mpc.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include <Eigen/QR>

namespace comand::control {
namespace {

Eigen::Vector2d unit(double angle_rad) noexcept {
  return {std::cos(angle_rad), std::sin(angle_rad)};
}

void require(bool ok, const char* name, double value, const char* expected) {
  if (!ok) {
    throw std::invalid_argument(std::string("footstep MPC parameter '") + name +
                                "' = " + std::to_string(value) + ": expected " + expected);
  }
}

void require_weights(const Eigen::Vector2d& w, const char* name) {
  require(std::isfinite(w.x()) && w.x() >= 0.0, name, w.x(), "a finite weight >= 0 (x)");
  require(std::isfinite(w.y()) && w.y() >= 0.0, name, w.y(), "a finite weight >= 0 (y)");
}

// Normals of the octagon's four pairs of faces, 45° apart.
constexpr std::array<double, 4> kOctagonCos{1.0, std::numbers::sqrt2 / 2.0, 0.0,
                                            -std::numbers::sqrt2 / 2.0};
constexpr std::array<double, 4> kOctagonSin{0.0, std::numbers::sqrt2 / 2.0, 1.0,
                                            std::numbers::sqrt2 / 2.0};
// The unconstrained plan is accepted when no constraint is violated by more than this.
constexpr double kAcceptViolationM = 1e-12;
// A constraint is reported (flags) when its slack is below this.
constexpr double kTightM = 1e-9;
// A QP solution violating a constraint by more than this is treated as a failure.
constexpr double kQpViolationM = 1e-8;

}  // namespace

const char* to_string(FootstepConstraintStatus status) noexcept {
  switch (status) {
    case FootstepConstraintStatus::kOff:
      return "off";
    case FootstepConstraintStatus::kInactive:
      return "inactive";
    case FootstepConstraintStatus::kActive:
      return "active";
    case FootstepConstraintStatus::kInfeasible:
      return "infeasible";
    case FootstepConstraintStatus::kQpFailed:
      return "qp_failed";
  }
  return "unknown";
}

void FootstepMpc::configure(const FootstepMpcParams& p) {
  configured_ = false;
  require(std::isfinite(p.com_height_m) && p.com_height_m > 0.05 && p.com_height_m < 5.0,
          "com_height_m", p.com_height_m, "in (0.05, 5) m");
  require(std::isfinite(p.gravity_mps2) && p.gravity_mps2 > 0.0, "gravity_mps2", p.gravity_mps2,
          "> 0 m/s^2");
  require(std::isfinite(p.step_duration_s) && p.step_duration_s >= 0.05 && p.step_duration_s <= 5.0,
          "step_duration_s", p.step_duration_s, "in [0.05, 5] s");
  require(
      std::isfinite(p.half_step_width_m) && p.half_step_width_m >= 0.0 && p.half_step_width_m < 1.0,
      "half_step_width_m", p.half_step_width_m, "in [0, 1) m");
  require(p.horizon >= 1 && p.horizon <= kMaxFootstepHorizon, "horizon", p.horizon,
          "an integer in [1, 10]");
  require_weights(p.weight_com_midpoint, "weight_com_midpoint");
  require_weights(p.weight_com_velocity, "weight_com_velocity");
  require_weights(p.weight_footstep, "weight_footstep");
  require_weights(p.weight_footstep_delta, "weight_footstep_delta");
  require(std::isfinite(p.friction_mu) && p.friction_mu > 0.0 && p.friction_mu <= 2.0,
          "friction_mu", p.friction_mu, "in (0, 2]");
  require(
      std::isfinite(p.min_step_width_m) && p.min_step_width_m >= 0.0 && p.min_step_width_m < 1.0,
      "min_step_width_m", p.min_step_width_m, "in [0, 1) m");
  require(
      std::isfinite(p.max_step_length_m) && p.max_step_length_m > 0.0 && p.max_step_length_m <= 2.0,
      "max_step_length_m", p.max_step_length_m, "in (0, 2] m");
  require(
      std::isfinite(p.max_step_width_m) && p.max_step_width_m > 0.0 && p.max_step_width_m <= 2.0,
      "max_step_width_m", p.max_step_width_m, "in (0, 2] m");
  require(p.max_step_width_m >= p.min_step_width_m, "max_step_width_m", p.max_step_width_m,
          ">= min_step_width_m");

  params_ = p;
  tau_s_ = lipm_time_constant_s(p.com_height_m, p.gravity_mps2);
  lipm_matrices(lipm_step(p.step_duration_s, tau_s_), a_, b_);

  const int n = p.horizon;
  const int vars = 2 * n;
  const int rows = 8 * n;
  // Sensitivity of the state at the start of phase k to the footsteps: G_1 = 0,
  // G_{k+1} = A G_k + B E_k (E_k selects footstep k).
  Eigen::Matrix<double, 4, Eigen::Dynamic, 0, 4, kMaxVars> g_prev(4, vars), g_next(4, vars);
  g_prev.setZero();
  position_sensitivity_.setZero(2 * (n + 1), vars);  // rows of k = 1 stay zero
  m_.setZero(rows, vars);
  weights_.setZero(rows);
  for (int i = 1; i <= n; ++i) {
    g_next = a_ * g_prev;
    g_next.middleCols(2 * (i - 1), 2) += b_;
    const int r = 8 * (i - 1);
    m_.middleRows(r, 2) = g_next.topRows(2) + g_prev.topRows(2);      // Q_q: midpoint
    m_.middleRows(r + 2, 2) = g_next.topRows(2) - g_prev.topRows(2);  // Q_dq: displacement
    m_.block(r + 4, 2 * (i - 1), 2, 2).setIdentity();                 // Q_p: footstep
    if (i < n) {                                                      // Q_dp: step difference
      m_.block(r + 6, 2 * i, 2, 2).setIdentity();
      m_.block(r + 6, 2 * (i - 1), 2, 2) -= Eigen::Matrix2d::Identity();
      weights_.segment(r + 6, 2) = p.weight_footstep_delta;
    }
    weights_.segment(r, 2) = p.weight_com_midpoint;
    weights_.segment(r + 2, 2) = p.weight_com_velocity;
    weights_.segment(r + 4, 2) = p.weight_footstep;
    position_sensitivity_.middleRows(2 * i, 2) = g_next.topRows(2);
    g_prev = g_next;
  }
  // K = (W^½ M)⁺ W^½ via column-pivoting QR; rank deficiency means some footstep is not costed.
  const Residual sqrt_w = weights_.cwiseSqrt();
  const Jac weighted = sqrt_w.asDiagonal() * m_;
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(weighted);
  if (qr.rank() < vars) {
    throw std::invalid_argument(
        "footstep MPC: the weights leave some footstep unconstrained (Hessian singular); "
        "make weight_footstep > 0 on both axes");
  }
  const Eigen::MatrixXd pseudo_inverse = qr.solve(Eigen::MatrixXd::Identity(rows, rows));
  solution_operator_ = pseudo_inverse * sqrt_w.asDiagonal();
  c_.setZero(rows);
  r_.setZero(rows);
  u_.setZero(vars);
  u_constrained_.setZero(vars);
  // z = R Pᵀ u turns the cost into ½‖z − z*‖² (+ const): W^½M P = Q R.
  const Eigen::MatrixXd r = qr.matrixR().topLeftCorner(vars, vars).triangularView<Eigen::Upper>();
  const Eigen::MatrixXd r_inv =
      r.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(vars, vars));
  to_z_ = r * qr.colsPermutation().transpose();
  from_z_ = qr.colsPermutation() * r_inv;
  configure_constraints();
  configured_ = true;
}

void FootstepMpc::configure_constraints() {
  const FootstepMpcParams& p = params_;
  const int n = p.horizon;
  const int vars = 2 * n;
  friction_phase_rows_ = p.friction_at_touchdown ? 8 : 4;
  friction_rows_ = p.friction_constraint ? friction_phase_rows_ * n : 0;
  step_forward_offset_ = p.reach_constraint ? 0 : -1;
  step_lateral_offset_ =
      (p.reach_constraint || p.crossing_constraint) ? (p.reach_constraint ? 1 : 0) : -1;
  step_row_stride_ = (step_forward_offset_ >= 0 ? 1 : 0) + (step_lateral_offset_ >= 0 ? 1 : 0);
  friction_radius_m_ = p.friction_mu * p.com_height_m * std::cos(std::numbers::pi / 8.0);
  step_rows_ = n * step_row_stride_;
  const int ineq = step_rows_ + friction_rows_;

  qp_ = qp::QpProblem(qp::QpDimensions{vars, 0, ineq});
  qp_solver_ = qp::QpSolver(qp::QpDimensions{vars, 0, ineq});
  qp_.H().setIdentity();
  // Friction rows are constant: n_dᵀ (p_com(k) − p_base[i]) with k = i (start), i + 1 (end).
  Eigen::Matrix<double, 2, Eigen::Dynamic> lin(2, vars);
  for (int i = 1; i <= n && friction_rows_ > 0; ++i) {
    for (int end = p.friction_at_touchdown ? 0 : 1; end < 2; ++end) {
      const int k = i + end;
      lin = position_sensitivity_.middleRows(2 * (k - 1), 2);
      lin.middleCols(2 * (i - 1), 2) -= Eigen::Matrix2d::Identity();
      for (int d = 0; d < 4; ++d) {
        const int row = step_rows_ + friction_phase_rows_ * (i - 1) +
                        (p.friction_at_touchdown ? 4 * end : 0) + d;
        qp_.C().row(row) = (kOctagonCos[static_cast<std::size_t>(d)] * lin.row(0) +
                            kOctagonSin[static_cast<std::size_t>(d)] * lin.row(1)) *
                           from_z_;
      }
    }
  }
  qp_settings_ = qp::QpSettings{};
  qp_settings_.warm_start = true;
  qp_solved_once_ = false;
  has_last_support_ = false;
}

void FootstepMpc::reference(const FootstepMpcInput& in, FootstepPlan& plan) const noexcept {
  const int n = params_.horizon;
  const double d = params_.half_step_width_m;
  const double dt = params_.step_duration_s;
  const double s = in.support == Support::kRight ? 1.0 : -1.0;
  constexpr double kHalfPi = std::numbers::pi / 2.0;
  // Per-phase deltas; one footstep per phase, so the midpoint advances v Δt (see header).
  const double dx = in.command_vx_mps * dt;
  const double dy = in.command_vy_mps * dt;
  const double dtheta = in.command_wz_radps * dt;

  plan.horizon = n;
  plan.heading_rad[0] = in.heading_rad;  // Eq. 14
  plan.reference_m[0] = in.stance_foot_m;
  plan.midpoint_m[0] = in.stance_foot_m + d * unit(in.heading_rad + s * kHalfPi);
  double sign = -1.0;             // (-1)^(i+1) at i = 0
  for (int i = 1; i <= n; ++i) {  // Eq. 15
    sign = -sign;
    const double prev = plan.heading_rad[i - 1];
    plan.heading_rad[i] = prev + dtheta;
    plan.midpoint_m[i] = plan.midpoint_m[i - 1] + dx * unit(prev) + dy * unit(prev + kHalfPi);
    plan.reference_m[i] = plan.midpoint_m[i] + d * unit(plan.heading_rad[i] + s * sign * kHalfPi);
  }
}

void FootstepMpc::residual_offset(const FootstepPlan& plan, const Eigen::Vector4d& first_state,
                                  const FootstepMpcInput& in, Residual& c) const noexcept {
  const int n = params_.horizon;
  const double dt = params_.step_duration_s;
  // Free response F_k of the state at the start of phase k (footsteps zero).
  Eigen::Vector4d f_prev = first_state;
  for (int i = 1; i <= n; ++i) {
    const Eigen::Vector4d f_next = a_ * f_prev;
    // v[i] of Eq. 15 (world frame) from the robot-frame command at heading θ[i].
    const double th = plan.heading_rad[i];
    const Eigen::Vector2d v =
        in.command_vx_mps * unit(th) + in.command_vy_mps * unit(th + std::numbers::pi / 2.0);
    const int r = 8 * (i - 1);
    c.segment(r, 2) = f_next.head<2>() + f_prev.head<2>() - 2.0 * plan.midpoint_m[i];
    c.segment(r + 2, 2) = f_next.head<2>() - f_prev.head<2>() - dt * v;
    c.segment(r + 4, 2) = -plan.reference_m[i];
    if (i < n) {
      c.segment(r + 6, 2) = -(plan.reference_m[i + 1] - plan.reference_m[i]);
    } else {
      c.segment(r + 6, 2).setZero();
    }
    f_prev = f_next;
  }
}

FootstepMpcStatus FootstepMpc::solve(const FootstepMpcInput& in, FootstepPlan& plan) noexcept {
  if (!configured_) return FootstepMpcStatus::kNotConfigured;
  const bool finite = in.com_position_m.allFinite() && in.com_velocity_mps.allFinite() &&
                      in.stance_foot_m.allFinite() && std::isfinite(in.heading_rad) &&
                      std::isfinite(in.command_vx_mps) && std::isfinite(in.command_vy_mps) &&
                      std::isfinite(in.command_wz_radps) && std::isfinite(in.remaining_s);
  if (!finite || in.remaining_s < 0.0 || in.remaining_s > max_remaining_s() * (1.0 + 1e-9)) {
    return FootstepMpcStatus::kInvalidInput;
  }
  const int n = params_.horizon;
  reference(in, plan);
  // Eq. 12: end of the current phase, over the remaining time, on the current stance foot.
  Eigen::Vector4d q1;
  plan.objective = unconstrained(in, plan, in.remaining_s, q1, c_, u_, r_);
  Eigen::Vector4d q0;
  q0 << in.com_position_m, in.com_velocity_mps;

  plan.footstep_m[0] = in.stance_foot_m;
  plan.com_state[0] = q0;
  plan.com_state[1] = q1;
  for (int i = 1; i <= n; ++i) {
    plan.footstep_m[i] = u_.segment<2>(2 * (i - 1));
    plan.com_state[i + 1] = a_ * plan.com_state[i] + b_ * plan.footstep_m[i];
  }
  plan.constraint_status = FootstepConstraintStatus::kOff;
  plan.qp_status = qp::QpStatus::kOptimal;
  plan.qp_iterations = 0;
  plan.constraint_flags.fill(0);
  plan.constraint_violation_m = 0.0;
  if (!any_constraint()) return FootstepMpcStatus::kOk;

  // Fast path: the unconstrained plan is feasible.
  if (check_constraints(in, plan) <= kAcceptViolationM) {
    plan.constraint_status = FootstepConstraintStatus::kInactive;
    qp_solver_.clear_warm_start();  // the next active set starts empty, like this one
    has_last_support_ = false;
    return FootstepMpcStatus::kOk;
  }
  if (has_last_support_ && in.support != last_support_) shift_warm_start();
  last_support_ = in.support;
  has_last_support_ = true;
  build_qp(in, plan);
  qp_settings_.hessian_unchanged = qp_solved_once_;  // H = I, set once in configure()
  const qp::QpStatus qp_status = qp_solver_.solve(qp_, qp_settings_);
  qp_solved_once_ = true;
  plan.qp_status = qp_status;
  plan.qp_iterations = qp_solver_.info().iterations;
  bool ok = qp_status == qp::QpStatus::kOptimal;
  bool fallback_solved = false;
  if (ok) {
    u_constrained_.noalias() = from_z_ * qp_solver_.x();
    propagate(u_constrained_, plan);
    ok = check_constraints(in, plan) <= kQpViolationM;
    plan.constraint_status = FootstepConstraintStatus::kActive;
  }
  if (!ok && friction_rows_ > 0 && step_rows_ > 0) {
    // Friction cannot be met: keep the always-feasible step rows (the first rows) only.
    if (qp_.resize(qp::QpDimensions{2 * n, 0, step_rows_})) {
      qp_solver_.clear_warm_start();
      fallback_solved = qp_solver_.solve(qp_, qp_settings_) == qp::QpStatus::kOptimal;
      if (fallback_solved) u_constrained_.noalias() = from_z_ * qp_solver_.x();
      (void)qp_.resize(qp::QpDimensions{2 * n, 0, step_rows_ + friction_rows_});
    }
  }
  if (!ok) {
    if (!fallback_solved) {
      u_constrained_ = u_;
      clamp_steps(in, plan, u_constrained_);
    }
    propagate(u_constrained_, plan);
    plan.constraint_violation_m = check_constraints(in, plan);
    plan.constraint_status = qp_status == qp::QpStatus::kInfeasible
                                 ? FootstepConstraintStatus::kInfeasible
                                 : FootstepConstraintStatus::kQpFailed;
    has_last_support_ = false;
  }
  r_.noalias() = m_ * u_constrained_;
  r_ += c_;
  plan.objective = (r_.array().square() * weights_.array()).sum();
  return FootstepMpcStatus::kOk;
}

double FootstepMpc::unconstrained(const FootstepMpcInput& in, const FootstepPlan& ref,
                                  double remaining_s, Eigen::Vector4d& q1, Residual& c, Vars& u,
                                  Residual& r) const noexcept {
  Eigen::Matrix4d a1;
  Eigen::Matrix<double, 4, 2> b1;
  lipm_matrices(lipm_step(remaining_s, tau_s_), a1, b1);
  Eigen::Vector4d q0;
  q0 << in.com_position_m, in.com_velocity_mps;
  q1 = a1 * q0 + b1 * in.stance_foot_m;
  residual_offset(ref, q1, in, c);
  u.noalias() = -solution_operator_ * c;
  r.noalias() = m_ * u;
  r += c;
  return (r.array().square() * weights_.array()).sum();
}

double FootstepMpc::timing_cost_with(const FootstepMpcInput& in, const FootstepPlan& ref,
                                     double remaining_s, double violation_weight) const noexcept {
  if (!(remaining_s >= 0.0) || remaining_s > max_remaining_s() * (1.0 + 1e-9)) {
    return std::numeric_limits<double>::infinity();
  }
  Eigen::Vector4d q1;
  Residual c;
  Vars u;
  Residual r;
  double cost = unconstrained(in, ref, remaining_s, q1, c, u, r);
  if (violation_weight > 0.0) {
    const Eigen::Vector2d step = u.segment<2>(0) - in.stance_foot_m;
    const double th = ref.heading_rad[1];
    const double forward = unit(th).dot(step);
    const double lateral = step_side(in.support, 1) * unit(th + std::numbers::pi / 2.0).dot(step);
    const double v = std::max(0.0, std::abs(forward) - params_.max_step_length_m) +
                     std::max(0.0, lateral - params_.max_step_width_m) +
                     std::max(0.0, params_.min_step_width_m - lateral);
    cost += violation_weight * v * v;
  }
  return std::isfinite(cost) ? cost : std::numeric_limits<double>::infinity();
}

double FootstepMpc::timing_cost(const FootstepMpcInput& in,
                                double violation_weight) const noexcept {
  double cost = std::numeric_limits<double>::infinity();
  timing_costs(in, {&in.remaining_s, 1}, violation_weight, {&cost, 1});
  return cost;
}

void FootstepMpc::timing_costs(const FootstepMpcInput& in, std::span<const double> remaining_s,
                               double violation_weight, std::span<double> cost) const noexcept {
  const std::size_t n = std::min(remaining_s.size(), cost.size());
  if (!configured_) {
    for (std::size_t k = 0; k < n; ++k) cost[k] = std::numeric_limits<double>::infinity();
    return;
  }
  FootstepPlan ref;
  reference(in, ref);
  for (std::size_t k = 0; k < n; ++k)
    cost[k] = timing_cost_with(in, ref, remaining_s[k], violation_weight);
}

double FootstepMpc::step_side(Support support, int i) noexcept {
  const double s = support == Support::kRight ? 1.0 : -1.0;
  return (i % 2 == 1) ? s : -s;  // s (-1)^(i+1), as in Eq. 15
}

void FootstepMpc::propagate(const Vars& u, FootstepPlan& plan) const noexcept {
  for (int i = 1; i <= params_.horizon; ++i) {
    plan.footstep_m[i] = u.segment<2>(2 * (i - 1));
    plan.com_state[i + 1] = a_ * plan.com_state[i] + b_ * plan.footstep_m[i];
  }
}

double FootstepMpc::check_constraints(const FootstepMpcInput& in,
                                      FootstepPlan& plan) const noexcept {
  const int n = params_.horizon;
  double violation = 0.0;
  plan.constraint_flags.fill(0);
  auto friction_slack = [&](const Eigen::Vector2d& e) {
    double slack = friction_radius_m_;
    for (std::size_t d = 0; d < 4; ++d) {
      slack = std::min(
          slack, friction_radius_m_ - std::abs(kOctagonCos[d] * e.x() + kOctagonSin[d] * e.y()));
    }
    return slack;
  };
  if (params_.friction_constraint) {
    if (friction_slack(plan.com_state[1].head<2>() - plan.footstep_m[0]) < -kTightM) {
      plan.constraint_flags[0] |= FootstepConstraintFlag::kFrictionEnd;
    }
    for (int i = 1; i <= n; ++i) {
      const auto idx = static_cast<std::size_t>(i);
      const double start =
          params_.friction_at_touchdown
              ? friction_slack(plan.com_state[idx].head<2>() - plan.footstep_m[idx])
              : friction_radius_m_;
      const double end = friction_slack(plan.com_state[idx + 1].head<2>() - plan.footstep_m[idx]);
      if (start < kTightM) plan.constraint_flags[idx] |= FootstepConstraintFlag::kFrictionStart;
      if (end < kTightM) plan.constraint_flags[idx] |= FootstepConstraintFlag::kFrictionEnd;
      violation = std::max({violation, -start, -end});
    }
  }
  if (step_row_stride_ > 0) {
    const FootstepMpcParams& p = params_;
    for (int i = 1; i <= n; ++i) {
      const auto idx = static_cast<std::size_t>(i);
      const double th = plan.heading_rad[idx];
      const Eigen::Vector2d step = plan.footstep_m[idx] - plan.footstep_m[idx - 1];
      const double forward = unit(th).dot(step);
      const double lateral = step_side(in.support, i) * unit(th + std::numbers::pi / 2.0).dot(step);
      if (p.reach_constraint) {
        const double length_slack = p.max_step_length_m - std::abs(forward);
        const double width_slack = p.max_step_width_m - lateral;
        if (length_slack < kTightM)
          plan.constraint_flags[idx] |= FootstepConstraintFlag::kReachLength;
        if (width_slack < kTightM)
          plan.constraint_flags[idx] |= FootstepConstraintFlag::kReachWidth;
        violation = std::max({violation, -length_slack, -width_slack});
      }
      if (p.crossing_constraint) {
        const double slack = lateral - p.min_step_width_m;
        if (slack < kTightM) plan.constraint_flags[idx] |= FootstepConstraintFlag::kCrossing;
        violation = std::max(violation, -slack);
      }
    }
  }
  return violation;
}

void FootstepMpc::build_qp(const FootstepMpcInput& in, const FootstepPlan& plan) noexcept {
  const FootstepMpcParams& p = params_;
  const int n = p.horizon;
  // Gradient of ½‖z − z*‖² with z* = S u* (u* the unconstrained solution).
  qp_.g().noalias() = -to_z_ * u_;
  if (friction_rows_ > 0) {
    // Free response (all footsteps zero) of the CoM position at the start of phase k.
    Eigen::Vector4d f = plan.com_state[1];
    for (int k = 1; k <= n + 1; ++k) {
      const Eigen::Vector2d pos = f.head<2>();
      // Phase k - 1 ends here (k ≥ 2) and phase k starts here (k ≤ n).
      for (int d = 0; d < 4; ++d) {
        const auto du = static_cast<std::size_t>(d);
        const double offset = kOctagonCos[du] * pos.x() + kOctagonSin[du] * pos.y();
        if (k <= n && p.friction_at_touchdown) {
          const int row = step_rows_ + friction_phase_rows_ * (k - 1) + d;
          qp_.l()(row) = -friction_radius_m_ - offset;
          qp_.u()(row) = friction_radius_m_ - offset;
        }
        if (k >= 2) {
          const int row =
              step_rows_ + friction_phase_rows_ * (k - 2) + (p.friction_at_touchdown ? 4 : 0) + d;
          qp_.l()(row) = -friction_radius_m_ - offset;
          qp_.u()(row) = friction_radius_m_ - offset;
        }
      }
      f = a_ * f;
    }
  }
  if (step_row_stride_ > 0) {
    const double lateral_lower = p.crossing_constraint ? p.min_step_width_m : -qp::kInf;
    const double lateral_upper = p.reach_constraint ? p.max_step_width_m : qp::kInf;
    for (int i = 1; i <= n; ++i) {
      const auto idx = static_cast<std::size_t>(i);
      const double th = plan.heading_rad[idx];
      const int base = (i - 1) * step_row_stride_;
      const int col = 2 * (i - 1);
      auto fill = [&](int row, const Eigen::Vector2d& dir, double lower, double upper) {
        // dirᵀ (u_i − u_{i−1}) in z: rows of T; u_0 is the stance foot (a constant).
        auto c = qp_.C().row(row);
        c.noalias() = dir.x() * from_z_.row(col) + dir.y() * from_z_.row(col + 1);
        double offset = 0.0;
        if (i >= 2) {
          c.noalias() -= dir.x() * from_z_.row(col - 2) + dir.y() * from_z_.row(col - 1);
        } else {
          offset = dir.dot(in.stance_foot_m);
        }
        qp_.l()(row) = lower + offset;
        qp_.u()(row) = upper + offset;
      };
      if (step_forward_offset_ >= 0) {
        fill(base + step_forward_offset_, unit(th), -p.max_step_length_m, p.max_step_length_m);
      }
      if (step_lateral_offset_ >= 0) {
        fill(base + step_lateral_offset_,
             step_side(in.support, i) * unit(th + std::numbers::pi / 2.0), lateral_lower,
             lateral_upper);
      }
    }
  }
}

void FootstepMpc::shift_warm_start() noexcept {
  const auto set = qp_solver_.active_set();
  std::size_t count = 0;
  for (const qp::ActiveConstraint& c : set) {
    if (c.kind != qp::ActiveKind::kLower && c.kind != qp::ActiveKind::kUpper) continue;
    qp::ActiveConstraint shifted = c;
    if (c.index >= step_rows_) {
      if (c.index - step_rows_ < friction_phase_rows_) continue;  // phase 1 is now the current one
      shifted.index = c.index - friction_phase_rows_;
    } else {
      if (c.index < step_row_stride_) continue;  // footstep 1 is now the stance foot
      shifted.index = c.index - step_row_stride_;
    }
    if (count < warm_scratch_.size()) warm_scratch_[count++] = shifted;
  }
  if (!qp_solver_.set_warm_start({warm_scratch_.data(), count})) qp_solver_.clear_warm_start();
}

void FootstepMpc::clamp_steps(const FootstepMpcInput& in, const FootstepPlan& plan,
                              Vars& u) const noexcept {
  const FootstepMpcParams& p = params_;
  Eigen::Vector2d prev = in.stance_foot_m;
  for (int i = 1; i <= p.horizon; ++i) {
    const double th = plan.heading_rad[static_cast<std::size_t>(i)];
    const Eigen::Vector2d forward_dir = unit(th);
    const Eigen::Vector2d lateral_dir =
        step_side(in.support, i) * unit(th + std::numbers::pi / 2.0);
    const Eigen::Vector2d step = u.segment<2>(2 * (i - 1)) - prev;
    const double forward = forward_dir.dot(step);
    const double lateral = lateral_dir.dot(step);
    double forward_clamped = forward;
    double lateral_clamped = lateral;
    if (p.reach_constraint) {
      forward_clamped = std::clamp(forward, -p.max_step_length_m, p.max_step_length_m);
      lateral_clamped = std::min(lateral, p.max_step_width_m);
    }
    if (p.crossing_constraint) lateral_clamped = std::max(lateral_clamped, p.min_step_width_m);
    if (forward_clamped != forward || lateral_clamped != lateral) {  // untouched steps stay exact
      u.segment<2>(2 * (i - 1)) =
          prev + forward_clamped * forward_dir + lateral_clamped * lateral_dir;
    }
    prev = u.segment<2>(2 * (i - 1));
  }
}

}  // namespace comand::control
