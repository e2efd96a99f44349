// Speed of the walking layers on COMAN: footstep MPC (paper: 0.2 ms with CVXGEN), layer 2, and one
// full layer-1 cycle (model update + QP build + solve; paper: 1.2 ms full, 0.7 ms reduced).
#include <benchmark/benchmark.h>

#include <cmath>
#include <filesystem>
#include <vector>

#include "bench/latency.hpp"
#include "control/controller.hpp"
#include "control/footstep_mpc.hpp"
#include "control/gait_generator.hpp"
#include "control/robot_description.hpp"
#include "control/wbc.hpp"

namespace {

using namespace comand::control;

void BM_FootstepMpc(benchmark::State& state) {
  FootstepMpcParams p;
  p.horizon = static_cast<int>(state.range(0));
  FootstepMpc mpc(p);
  FootstepMpcInput in;
  in.command_vx_mps = 0.2;
  in.command_wz_radps = 0.2;
  FootstepPlan plan;
  comand::bench::Latency lat;
  double t = 0;
  for (auto _ : state) {
    in.remaining_s = 0.4 - std::fmod(t, 0.39);
    in.com_velocity_mps.x() = 0.2 + 0.01 * std::sin(t);
    t += 0.001;
    lat.time([&] { benchmark::DoNotOptimize(mpc.solve(in, plan)); });
    benchmark::DoNotOptimize(plan.footstep_m[1]);
  }
  lat.report(state);
}
BENCHMARK(BM_FootstepMpc)->Arg(5)->Arg(10);

Robot& coman() {
  static Robot robot =
      load_robot(std::filesystem::path(COMAND_SOURCE_DIR) / "config/robots/coman/robot.yaml");
  return robot;
}

void BM_WholeBodyCycle(benchmark::State& state) {
  Robot& r = coman();
  WholeBodyController wbc(r.model, wbc_structure(r), WbcParams{});
  Eigen::VectorXd q = r.indices.nominal_q;
  Eigen::VectorXd v = Eigen::VectorXd::Zero(r.model.nv());
  std::vector<double> posture;
  for (int j : r.indices.upper_body_joints) posture.push_back(q(7 + j));
  WbcTask task;
  if (state.range(0) == 1) {
    task.contact = {false, true};
    task.foot_acc[0] << 0.5, 0.0, 1.0, 0.0, 0.0, 0.0;
  }
  int failures = 0;
  double iterations = 0;
  double previous_factor = 0;
  comand::bench::Latency lat;
  double t = 0;
  for (auto _ : state) {
    task.com_acc.y() = 0.3 * std::sin(t);
    v(6 + r.indices.leg_joints[0][0]) = 0.1 * std::cos(t);
    t += 0.01;
    WbcStatus st{};
    lat.time([&] { st = wbc.update(q, v, task, posture); });
    if (st != WbcStatus::kOk) ++failures;
    iterations += wbc.qp_info().iterations;
    previous_factor += wbc.qp_info().previous_factor_used || wbc.qp_info().working_set_factored;
  }
  lat.report(state);
  state.counters["qp_failures"] = failures;
  state.counters["qp_iterations"] = iterations / static_cast<double>(state.iterations());
  // Share of cycles whose QP ended on the previous cycle's working set (warm start, docs/qp.md).
  state.counters["qp_prev_factor"] = previous_factor / static_cast<double>(state.iterations());
  state.SetLabel(state.range(0) == 1 ? "single support" : "double support");
}
BENCHMARK(BM_WholeBodyCycle)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

void BM_GaitGenerator(benchmark::State& state) {
  GaitGenerator gait(GaitParams{});
  GaitInput in;
  in.foot[kLeft].p = {0, 0.08, 0};
  in.foot[kRight].p = {0, -0.08, 0};
  in.com_p = {0, 0, 0.48};
  gait.reset(in);
  in.walk = true;
  in.command.vx_mps = 0.2;
  GaitOutput out;
  for (auto _ : state) {
    gait.update(in, 0.001, out);
    // Ideal world: the CoM follows the demanded acceleration.
    in.com_v += out.com_acc * 0.001;
    in.com_p += in.com_v * 0.001;
    benchmark::DoNotOptimize(out.com_acc);
  }
}
BENCHMARK(BM_GaitGenerator);

}  // namespace

BENCHMARK_MAIN();
