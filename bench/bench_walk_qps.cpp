// Replays whole-body QPs recorded from a walking scenario (coman-scenario --dump-qp, QPS files in
// tests/data/qp/walk/ or in the directory named by COMAND_WALK_QPS_DIR), in recording order like
// consecutive control cycles: cold (fresh factorisation, no warm start), warm with the previous
// active set only re-added to a fresh factorisation (warm_refinement_steps = 0, the warm start
// before issue 17's change), warm (previous working set and factorisation, docs/qp.md) and warm
// with the factorisation reused when H is bit-identical to the previous one. Counters: p50_us / p99_us per solve, iterations (active-set changes), warm_adds, failures
// (non-optimal solves), obj_err and x_err (largest relative objective and solution differences to
// the cold solve), prev_factor (share of solves ended on the previous factorisation, see
// QpInfo::previous_factor_used) and refine_steps (refinement steps per solve).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "bench/latency.hpp"
#include "control/qp/qp_solver.hpp"
#include "control/qp/qps_reader.hpp"

namespace {

using namespace comand::control::qp;

struct Recorded {
  std::vector<DenseQp> problems;
  std::vector<double> objective;    // cold reference
  std::vector<Eigen::VectorXd> x;   // cold reference solution
  std::vector<char> same_hessian;   // H bit-identical to the previous problem's
  QpDimensions max{};
};

Recorded& recorded() {
  static Recorded r = [] {
    Recorded out;
    const char* env = std::getenv("COMAND_WALK_QPS_DIR");
    const std::filesystem::path dir =
        env != nullptr ? std::filesystem::path(env) : std::filesystem::path(COMAND_SOURCE_DIR) / "tests/data/qp/walk";
    std::vector<std::filesystem::path> files;
    if (std::filesystem::is_directory(dir)) {
      for (const auto& e : std::filesystem::directory_iterator(dir))
        if (e.path().extension() == ".qps") files.push_back(e.path());
    }
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
      out.problems.push_back(to_dense_qp(read_qps(f)));
      const QpDimensions d = out.problems.back().problem.dims();
      out.max = {std::max(out.max.n, d.n), std::max(out.max.n_eq, d.n_eq), std::max(out.max.n_ineq, d.n_ineq)};
    }
    QpSolver solver(out.max);
    for (std::size_t k = 0; k < out.problems.size(); ++k) {
      const QpProblem& p = out.problems[k].problem;
      (void)solver.solve(p, {});
      out.objective.push_back(solver.info().objective);
      out.x.emplace_back(solver.x());
      bool same = k > 0 && out.problems[k - 1].problem.dims() == p.dims();
      if (same) same = out.problems[k - 1].problem.H() == p.H();
      out.same_hessian.push_back(same ? 1 : 0);
    }
    std::cerr << "bench_walk_qps: " << out.problems.size() << " problems from " << dir << "\n";
    return out;
  }();
  return r;
}

enum class Mode { kCold, kWarmAddOnly, kWarm, kWarmReuse, kColdPresolved, kWarmPresolved };

void replay(benchmark::State& state, Mode mode) {
  Recorded& r = recorded();
  if (r.problems.empty()) {
    state.SkipWithError("no recorded QPs (tests/data/qp/walk or COMAND_WALK_QPS_DIR)");
    return;
  }
  QpSolver solver(r.max);
  for (const DenseQp& d : r.problems) (void)solver.solve(d.problem, {});  // prime the warm set
  comand::bench::Latency lat;
  std::size_t k = 0;
  double iterations = 0.0;
  double warm_adds = 0.0;
  double failures = 0.0;
  double obj_err = 0.0;
  double x_err = 0.0;
  double previous_factor = 0.0;
  double refinement = 0.0;
  double factored = 0.0;
  for (auto _ : state) {
    const QpProblem& p = r.problems[k].problem;
    QpSettings s;
    s.warm_start = mode != Mode::kCold && mode != Mode::kColdPresolved;
    s.presolve_singletons = mode == Mode::kColdPresolved || mode == Mode::kWarmPresolved;
    // The warm start before issue 17's change: warm set re-added to a fresh factorisation only.
    if (mode == Mode::kWarmAddOnly) s.warm_refinement_steps = 0;
    s.hessian_unchanged = mode == Mode::kWarmReuse && r.same_hessian[k] != 0;
    if (!s.warm_start) solver.invalidate_factorization();
    QpStatus st{};
    lat.time([&] { st = solver.solve(p, s); });
    benchmark::DoNotOptimize(st);
    failures += st != QpStatus::kOptimal;
    iterations += solver.info().iterations;
    warm_adds += solver.info().warm_start_adds;
    previous_factor += solver.info().previous_factor_used;
    refinement += solver.info().refinement_steps;
    factored += solver.info().working_set_factored;
    x_err = std::max(x_err, (solver.x() - r.x[k]).lpNorm<Eigen::Infinity>() /
                                (1.0 + r.x[k].lpNorm<Eigen::Infinity>()));
    const double ref = r.objective[k];
    obj_err = std::max(obj_err, std::abs(solver.info().objective - ref) / (1.0 + std::abs(ref)));
    k = (k + 1) % r.problems.size();
  }
  const double runs = static_cast<double>(state.iterations());
  state.counters["iterations"] = iterations / runs;
  state.counters["warm_adds"] = warm_adds / runs;
  state.counters["failures"] = failures;
  state.counters["obj_err"] = obj_err;
  state.counters["x_err"] = x_err;
  state.counters["prev_factor"] = previous_factor / runs;
  state.counters["refine_steps"] = refinement / runs;
  state.counters["ws_factored"] = factored / runs;
  state.counters["problems"] = static_cast<double>(r.problems.size());
  lat.report(state);
}

// The best case of a warm start by iterative refinement: every QP k refined on the exact
// factorisation (J, R of a dual solve, untimed) of QP k − 1, i.e. the previous control cycle, with
// up to 40 steps. Timed: the warm solve (definiteness Cholesky, refinement, optimality test, KKT
// report). Counters: prev_factor (share of solves ended by the refinement), refine_steps (steps
// per refined solve), obj_err against the cold solve; docs/performance.md, seventh session.
void BM_WalkQpRefineOnPreviousCycle(benchmark::State& state) {
  Recorded& r = recorded();
  if (r.problems.size() < 2) {
    state.SkipWithError("fewer than 2 recorded QPs");
    return;
  }
  QpSolver solver(r.max);
  comand::bench::Latency lat;
  std::size_t k = 1;
  double refined = 0.0;
  double steps = 0.0;
  double obj_err = 0.0;
  double runs = 0.0;
  QpSettings dual;
  dual.equalities_first = false;  // forms J, R for the refinement
  QpSettings warm;
  warm.warm_start = true;
  warm.warm_working_set_factor = false;  // refine on the previous factorisation only
  warm.warm_refinement_steps = 40;
  for (auto _ : state) {
    state.PauseTiming();
    while (r.problems[k - 1].problem.dims() != r.problems[k].problem.dims()) {
      k = k + 1 < r.problems.size() ? k + 1 : 1;
    }
    solver.invalidate_factorization();
    solver.clear_warm_start();
    benchmark::DoNotOptimize(solver.solve(r.problems[k - 1].problem, dual));
    state.ResumeTiming();
    QpStatus st{};
    lat.time([&] { st = solver.solve(r.problems[k].problem, warm); });
    benchmark::DoNotOptimize(st);
    runs += 1.0;
    if (solver.info().previous_factor_used) {
      refined += 1.0;
      steps += solver.info().refinement_steps;
    }
    const double ref = r.objective[k];
    obj_err = std::max(obj_err, std::abs(solver.info().objective - ref) / (1.0 + std::abs(ref)));
    k = k + 1 < r.problems.size() ? k + 1 : 1;
  }
  state.counters["prev_factor"] = refined / std::max(runs, 1.0);
  state.counters["refine_steps"] = steps / std::max(refined, 1.0);
  state.counters["obj_err"] = obj_err;
  lat.report(state);
}

void BM_WalkQpCold(benchmark::State& state) { replay(state, Mode::kCold); }
void BM_WalkQpWarmAddOnly(benchmark::State& state) { replay(state, Mode::kWarmAddOnly); }
void BM_WalkQpWarm(benchmark::State& state) { replay(state, Mode::kWarm); }
void BM_WalkQpWarmHessianReused(benchmark::State& state) { replay(state, Mode::kWarmReuse); }
// Singleton elimination (QpSettings::presolve_singletons, off by default): stance and CoM slacks out.
void BM_WalkQpColdPresolved(benchmark::State& state) { replay(state, Mode::kColdPresolved); }
void BM_WalkQpWarmPresolved(benchmark::State& state) { replay(state, Mode::kWarmPresolved); }

BENCHMARK(BM_WalkQpCold)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_WalkQpWarmAddOnly)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_WalkQpWarm)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_WalkQpWarmHessianReused)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_WalkQpColdPresolved)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_WalkQpWarmPresolved)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_WalkQpRefineOnPreviousCycle)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
