// Rigid-body algorithms on COMAN (project URDF, else the public reference URDF) at a fixed random
// state. Measures only; tests assert behaviour.

#include "bench/latency.hpp"
#include "control/dynamics.hpp"
#include "control/model.hpp"

#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>
#include <random>

namespace {

using namespace comand::control;

struct Fixture {
  Fixture()
      : model(Model::from_urdf_file(urdf())), data(model), q(model.nq()), v(model.nv()), a(model.nv()),
        jacobian(6, model.nv()) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int k = 0; k < model.nq(); ++k) q(k) = u(rng);
    q.segment<4>(3).normalize();
    for (int k = 0; k < model.nv(); ++k) {
      v(k) = u(rng);
      a(k) = u(rng);
    }
    frame = model.find_frame("l_sole").value_or(model.num_frames() - 1);
  }
  static std::filesystem::path urdf() {
    const std::filesystem::path source = COMAND_SOURCE_DIR;
    const auto project = source / "config" / "robots" / "coman" / "coman.urdf";
    return std::filesystem::exists(project) ? project : source / ".." / "shared" / "reference" / "coman" / "coman.urdf";
  }
  Model model;
  Data data;
  Eigen::VectorXd q, v, a;
  Matrix6X jacobian;
  int frame = 0;
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

void check(DynamicsStatus s, benchmark::State& state) {
  if (s != DynamicsStatus::ok) state.SkipWithError(to_string(s));
}

void BM_ForwardKinematics(benchmark::State& state) {
  Fixture& f = fixture();
  comand::bench::Latency lat;
  for (auto _ : state) lat.time([&] { check(forward_kinematics(f.model, f.data, f.q), state); });
  lat.report(state);
}
void BM_ForwardKinematicsWithVelocity(benchmark::State& state) {
  Fixture& f = fixture();
  comand::bench::Latency lat;
  for (auto _ : state) lat.time([&] { check(forward_kinematics(f.model, f.data, f.q, f.v), state); });
  lat.report(state);
}
void BM_FrameJacobian(benchmark::State& state) {
  Fixture& f = fixture();
  check(forward_kinematics(f.model, f.data, f.q, f.v), state);
  for (auto _ : state) {
    check(frame_jacobian(f.model, f.data, f.frame, ReferenceFrame::local_world_aligned, f.jacobian), state);
    benchmark::DoNotOptimize(f.jacobian.data());
  }
}
void BM_FrameJdotQdot(benchmark::State& state) {
  Fixture& f = fixture();
  check(forward_kinematics(f.model, f.data, f.q, f.v), state);
  Vector6 out;
  for (auto _ : state) {
    check(frame_jdot_qdot(f.model, f.data, f.frame, out), state);
    benchmark::DoNotOptimize(out.data());
  }
}
void BM_ComJacobian(benchmark::State& state) {
  Fixture& f = fixture();
  check(forward_kinematics(f.model, f.data, f.q), state);
  comand::bench::Latency lat;
  for (auto _ : state) lat.time([&] { check(com_jacobian(f.model, f.data), state); });
  lat.report(state);
}
void BM_Crba(benchmark::State& state) {
  Fixture& f = fixture();
  comand::bench::Latency lat;
  for (auto _ : state) lat.time([&] { check(crba(f.model, f.data, f.q), state); });
  lat.report(state);
}
void BM_NonlinearEffects(benchmark::State& state) {
  Fixture& f = fixture();
  comand::bench::Latency lat;
  for (auto _ : state) lat.time([&] { check(nonlinear_effects(f.model, f.data, f.q, f.v), state); });
  lat.report(state);
}
void BM_Rnea(benchmark::State& state) {
  Fixture& f = fixture();
  comand::bench::Latency lat;
  for (auto _ : state) lat.time([&] { check(rnea(f.model, f.data, f.q, f.v, f.a), state); });
  lat.report(state);
}
void BM_GeneralizedGravity(benchmark::State& state) {
  Fixture& f = fixture();
  comand::bench::Latency lat;
  for (auto _ : state) lat.time([&] { check(generalized_gravity(f.model, f.data, f.q), state); });
  lat.report(state);
}
void BM_ComputeAllTerms(benchmark::State& state) {
  Fixture& f = fixture();
  comand::bench::Latency lat;
  for (auto _ : state) lat.time([&] { check(compute_all_terms(f.model, f.data, f.q, f.v), state); });
  lat.report(state);
}

// What the whole-body controller's prepare() needs from the dynamics each cycle: all terms plus
// the local_world_aligned Jacobians of both soles.
void BM_ComputeAllTermsAndSoleJacobians(benchmark::State& state) {
  Fixture& f = fixture();
  const int left = f.model.find_frame("l_sole").value_or(f.model.num_frames() - 1);
  const int right = f.model.find_frame("r_sole").value_or(f.model.num_frames() - 2);
  Matrix6X jr(6, f.model.nv());
  comand::bench::Latency lat;
  for (auto _ : state) {
    lat.time([&] {
      check(compute_all_terms(f.model, f.data, f.q, f.v), state);
      check(frame_jacobian(f.model, f.data, left, ReferenceFrame::local_world_aligned, f.jacobian), state);
      check(frame_jacobian(f.model, f.data, right, ReferenceFrame::local_world_aligned, jr), state);
    });
    benchmark::DoNotOptimize(f.jacobian.data());
    benchmark::DoNotOptimize(jr.data());
  }
  lat.report(state);
}

BENCHMARK(BM_ForwardKinematics);
BENCHMARK(BM_ForwardKinematicsWithVelocity);
BENCHMARK(BM_FrameJacobian);
BENCHMARK(BM_FrameJdotQdot);
BENCHMARK(BM_ComJacobian);
BENCHMARK(BM_Crba);
BENCHMARK(BM_NonlinearEffects);
BENCHMARK(BM_Rnea);
BENCHMARK(BM_GeneralizedGravity);
BENCHMARK(BM_ComputeAllTerms);
BENCHMARK(BM_ComputeAllTermsAndSoleJacobians);

}  // namespace

BENCHMARK_MAIN();
