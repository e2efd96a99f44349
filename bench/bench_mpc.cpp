// Speed of the L3 footstep MPC alone (paper: 0.2 ms with CVXGEN on a 1.7 GHz Core i5), with and
// without the optional constraints, for horizons N = 3, 5, 8, 10.
//
// Each benchmark replays a precomputed sequence of 1 ms control cycles of a LIPM walk closed on the
// MPC itself (the swing foot lands on footstep[1] at the end of each 0.4 s phase), like a run of
// the controller. Counters per solve: `active` (QP path), `inactive` (unconstrained plan feasible),
// `fallback` (QP infeasible), `qp_iter` (active-set changes).
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "bench/latency.hpp"
#include "control/footstep_mpc.hpp"

namespace {

using namespace comand::control;

FootstepMpcParams params_for(int horizon, bool constrained) {
  FootstepMpcParams p;
  p.horizon = horizon;
  p.friction_constraint = constrained;
  p.crossing_constraint = constrained;
  p.reach_constraint = constrained;
  return p;
}

// Cycles of a closed-loop LIPM walk at 0.2 m/s turning at wz, starting on the straight limit
// cycle; `push` is added to the CoM velocity `push_at_s` after the start. With `only_active`,
// only the cycles where the constraints are active (QP path) are kept.
std::vector<FootstepMpcInput> walk_cycles(const FootstepMpcParams& p, double wz,
                                          const Eigen::Vector2d& push, double push_at_s, int cycles,
                                          bool only_active) {
  FootstepMpc mpc(p);
  const double tau = lipm_time_constant_s(p.com_height_m, p.gravity_mps2);
  const double dt = 0.001;
  const LipmStep tick = lipm_step(dt, tau);
  const LipmStep phase = lipm_step(p.step_duration_s, tau);
  const double v = 0.2;
  const double a = 0.5 * v * p.step_duration_s;
  Eigen::Vector2d stance(0.0, -p.half_step_width_m);
  Eigen::Vector2d com(stance.x() - a, 0.0);
  Eigen::Vector2d vel(a * (1.0 + phase.c) / (tau * phase.s),
                      p.half_step_width_m * (1.0 - phase.c) / (tau * phase.s));
  Support support = Support::kRight;
  double heading = 0.0;
  const int ticks = static_cast<int>(std::lround(p.step_duration_s / dt));
  int tick_in_phase = 0;
  std::vector<FootstepMpcInput> out;
  FootstepPlan plan;
  for (int k = 0; k < cycles; ++k) {
    if (k == static_cast<int>(std::lround(push_at_s / dt))) vel += push;
    FootstepMpcInput in;
    in.com_position_m = com;
    in.com_velocity_mps = vel;
    in.stance_foot_m = stance;
    in.support = support;
    in.heading_rad = heading;
    in.remaining_s = (ticks - tick_in_phase) * dt;
    in.command_vx_mps = v;
    in.command_wz_radps = wz;
    (void)mpc.solve(in, plan);
    if (!only_active || plan.constraint_status == FootstepConstraintStatus::kActive) {
      out.push_back(in);
    }
    for (int axis = 0; axis < 2; ++axis) {
      const double pos = com(axis), vv = vel(axis);
      com(axis) = tick.position(pos, vv, stance(axis));
      vel(axis) = tick.velocity(pos, vv, stance(axis));
    }
    if (++tick_in_phase == ticks) {
      tick_in_phase = 0;
      stance = plan.footstep_m[1];
      support = other(support);
      heading += wz * p.step_duration_s;
    }
  }
  return out;
}

void run(benchmark::State& state, const FootstepMpcParams& p,
         const std::vector<FootstepMpcInput>& inputs) {
  if (inputs.empty()) {
    state.SkipWithError("no input cycles");
    return;
  }
  FootstepMpc mpc(p);
  FootstepPlan plan;
  std::size_t i = 0;
  double active = 0, inactive = 0, fallback = 0, iterations = 0, solves = 0;
  comand::bench::Latency lat;
  for (auto _ : state) {
    lat.time([&] { benchmark::DoNotOptimize(mpc.solve(inputs[i], plan)); });
    benchmark::DoNotOptimize(plan.footstep_m[1]);
    active += plan.constraint_status == FootstepConstraintStatus::kActive;
    inactive += plan.constraint_status == FootstepConstraintStatus::kInactive;
    fallback += plan.constraint_status == FootstepConstraintStatus::kInfeasible ||
                plan.constraint_status == FootstepConstraintStatus::kQpFailed;
    iterations += plan.qp_iterations;
    solves += 1;
    i = (i + 1) % inputs.size();
  }
  state.counters["active"] = active / solves;
  state.counters["inactive"] = inactive / solves;
  state.counters["fallback"] = fallback / solves;
  state.counters["qp_iter"] = iterations / solves;
  state.counters["cycles"] = static_cast<double>(inputs.size());
  lat.report(state);
}

// Constraints off: the precomputed solution operator, one matrix-vector product.
void BM_MpcUnconstrained(benchmark::State& state) {
  const FootstepMpcParams p = params_for(static_cast<int>(state.range(0)), false);
  run(state, p, walk_cycles(p, 0.2, {0.0, 0.0}, 0.0, 1600, false));
}

// All constraints on, steady walking while turning: the unconstrained plan is checked and kept.
void BM_MpcConstrainedInactive(benchmark::State& state) {
  const FootstepMpcParams p = params_for(static_cast<int>(state.range(0)), true);
  run(state, p, walk_cycles(p, 0.2, {0.0, 0.0}, 0.0, 1600, false));
}

// All constraints on, the cycles after a forward-outward push (0.3, 0.2) m/s half-way through
// a right-support phase where they are active (QP path; ~600 of 1600 cycles for N = 5).
void BM_MpcConstrainedActive(benchmark::State& state) {
  const FootstepMpcParams p = params_for(static_cast<int>(state.range(0)), true);
  run(state, p, walk_cycles(p, 0.0, {0.3, 0.2}, 0.2, 1600, true));
}

// Friction alone after a strong forward push (QP path, only friction rows).
void BM_MpcFrictionActive(benchmark::State& state) {
  FootstepMpcParams p = params_for(static_cast<int>(state.range(0)), false);
  p.friction_constraint = true;
  p.friction_mu = 0.45;
  run(state, p, walk_cycles(p, 0.0, {0.6, 0.0}, 0.2, 1600, true));
}

// All constraints on with μ = 0.05: every QP is infeasible, then the fallback QP (no friction).
void BM_MpcInfeasibleFallback(benchmark::State& state) {
  FootstepMpcParams p = params_for(static_cast<int>(state.range(0)), true);
  p.friction_mu = 0.05;
  run(state, p, walk_cycles(params_for(p.horizon, false), 0.2, {0.0, 0.0}, 0.0, 1600, false));
}

BENCHMARK(BM_MpcUnconstrained)->Arg(3)->Arg(5)->Arg(8)->Arg(10);
BENCHMARK(BM_MpcConstrainedInactive)->Arg(3)->Arg(5)->Arg(8)->Arg(10);
BENCHMARK(BM_MpcConstrainedActive)->Arg(3)->Arg(5)->Arg(8)->Arg(10);
BENCHMARK(BM_MpcFrictionActive)->Arg(3)->Arg(5)->Arg(8)->Arg(10);
BENCHMARK(BM_MpcInfeasibleFallback)->Arg(3)->Arg(5)->Arg(8)->Arg(10);

}  // namespace

BENCHMARK_MAIN();
