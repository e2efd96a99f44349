// Goldfarb–Idnani QP solver: KKT certificates on seeded random problems, analytic solutions,
// infeasibility, degenerate input, warm start, factorisation reuse, semidefinite H, no allocation.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <string>
#include <limits>
#include <random>
#include <vector>

#include "control/qp/qp_problem.hpp"
#include "control/qp/qp_solver.hpp"
#include "tests/support/alloc_counter.hpp"

namespace comand::control::qp {
namespace {

constexpr double kKktTol = 1e-9;

// KKT residuals recomputed here from the problem and the returned primal/dual point (independent of
// the solver's own report). Convention: H x + g = Aᵀy + Cᵀz + w, z_i > 0 at the lower side.
struct Kkt {
  double stationarity = 0.0;
  double primal = 0.0;
  double dual = 0.0;
  double complementarity = 0.0;
};

void check_side(double v, double lo, double hi, double mu, Kkt& k) {
  k.primal = std::max({k.primal, lo - v, v - hi});
  if (mu > 0.0) {
    if (std::isfinite(lo)) {
      k.complementarity = std::max(k.complementarity, mu * std::abs(v - lo));
    } else {
      k.dual = std::max(k.dual, mu);
    }
  } else if (mu < 0.0) {
    if (std::isfinite(hi)) {
      k.complementarity = std::max(k.complementarity, -mu * std::abs(hi - v));
    } else {
      k.dual = std::max(k.dual, -mu);
    }
  }
}

Kkt kkt_of(const QpProblem& p, const QpSolver& s) {
  Kkt k;
  const Eigen::VectorXd x = s.x();
  const Eigen::VectorXd y = s.y();
  const Eigen::VectorXd z = s.z();
  const Eigen::VectorXd w = s.w();
  const Eigen::VectorXd st = p.H() * x + p.g() - p.A().transpose() * y - p.C().transpose() * z - w;
  k.stationarity = st.size() > 0 ? st.lpNorm<Eigen::Infinity>() : 0.0;
  if (p.dims().n_eq > 0) k.primal = (p.A() * x - p.b()).lpNorm<Eigen::Infinity>();
  const Eigen::VectorXd cx = p.C() * x;
  for (int i = 0; i < p.dims().n_ineq; ++i) check_side(cx(i), p.l()(i), p.u()(i), z(i), k);
  for (int j = 0; j < p.dims().n; ++j) check_side(x(j), p.x_lower()(j), p.x_upper()(j), w(j), k);
  return k;
}

void expect_kkt(const QpProblem& p, const QpSolver& s, double tol = kKktTol) {
  const Kkt k = kkt_of(p, s);
  EXPECT_LE(k.stationarity, tol);
  EXPECT_LE(k.primal, tol);
  EXPECT_LE(k.dual, tol);
  EXPECT_LE(k.complementarity, tol);
  // The solver's own certificate agrees.
  EXPECT_LE(s.info().kkt.max(), tol);
  EXPECT_NEAR(s.info().kkt.stationarity, k.stationarity, 1e-12);
}

// The same problem with every zero of H (and of A and C when asked) replaced by 1e-300: the
// Cholesky envelope is then full (every column from all earlier ones), the reference for the
// envelope-following factorisations.
void copy_with_full_envelope(const QpProblem& sparse, QpProblem& dense, bool fill_constraints) {
  ASSERT_TRUE(dense.resize(sparse.dims()));
  const auto fill = [](double v) { return v == 0.0 ? 1e-300 : v; };
  dense.H() = sparse.H().unaryExpr(fill);
  dense.g() = sparse.g();
  dense.b() = sparse.b();
  dense.l() = sparse.l();
  dense.u() = sparse.u();
  dense.x_lower() = sparse.x_lower();
  dense.x_upper() = sparse.x_upper();
  dense.A() = fill_constraints ? Eigen::MatrixXd(sparse.A().unaryExpr(fill)) : Eigen::MatrixXd(sparse.A());
  dense.C() = fill_constraints ? Eigen::MatrixXd(sparse.C().unaryExpr(fill)) : Eigen::MatrixXd(sparse.C());
}

// a solved `sparse`, b its full-envelope copy: both optimal, classified alike, the same solution.
void expect_same_solution(const QpProblem& sparse, const QpProblem& dense, QpSolver& a, QpSolver& b,
                          bool regularized) {
  ASSERT_EQ(a.solve(sparse, {}), QpStatus::kOptimal);
  ASSERT_EQ(b.solve(dense, {}), QpStatus::kOptimal);
  EXPECT_EQ(a.info().regularized, regularized);
  EXPECT_EQ(b.info().regularized, regularized);
  EXPECT_EQ(a.info().active_count, b.info().active_count);
  const double obj = b.info().objective;
  EXPECT_NEAR(a.info().objective, obj, 1e-10 * (1.0 + std::abs(obj)));
  EXPECT_LT((a.x() - b.x()).lpNorm<Eigen::Infinity>(), 1e-8 * (1.0 + b.x().lpNorm<Eigen::Infinity>()));
  expect_kkt(sparse, a);
}

// Random strictly convex problem with a known feasible point; a mix of two-sided, one-sided and
// equality-like (l = u) rows, and variable bounds on some variables.
void random_problem(std::mt19937& rng, int n, int n_eq, int n_ineq, QpProblem& p,
                    double hessian_shift = 0.1) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  ASSERT_TRUE(p.resize({n, n_eq, n_ineq}));
  p.set_zero();
  Eigen::MatrixXd M(n, n);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) M(i, j) = normal(rng);
  }
  p.H() = M.transpose() * M / n + hessian_shift * Eigen::MatrixXd::Identity(n, n);
  Eigen::VectorXd x_feas(n);
  for (int i = 0; i < n; ++i) {
    p.g()(i) = 3.0 * normal(rng);
    x_feas(i) = normal(rng);
  }
  for (int r = 0; r < n_eq; ++r) {
    for (int j = 0; j < n; ++j) p.A()(r, j) = normal(rng);
  }
  p.b() = p.A() * x_feas;
  for (int r = 0; r < n_ineq; ++r) {
    for (int j = 0; j < n; ++j) p.C()(r, j) = normal(rng);
    const double v = p.C().row(r).dot(x_feas);
    const double kind = unit(rng);
    if (kind < 0.4) {
      p.l()(r) = v - 0.5 * unit(rng);
      p.u()(r) = v + 0.5 * unit(rng);
    } else if (kind < 0.7) {
      p.l()(r) = v - unit(rng);
    } else {
      p.u()(r) = v + unit(rng);
    }
  }
  for (int j = 0; j < n; ++j) {
    if (unit(rng) < 0.3) {
      p.x_lower()(j) = x_feas(j) - 0.3 * unit(rng);
      p.x_upper()(j) = x_feas(j) + 0.3 * unit(rng);
    }
  }
}

TEST(QpSolver, UnconstrainedMinimumIsNewtonStep) {
  QpProblem p({3, 0, 0});
  p.H() << 4, 1, 0, 1, 3, 1, 0, 1, 2;
  p.g() << 1, -2, 3;
  QpSolver s({3, 0, 0});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  const Eigen::VectorXd expected = -p.H().ldlt().solve(p.g());
  EXPECT_LE((s.x() - expected).lpNorm<Eigen::Infinity>(), 1e-12);
  EXPECT_EQ(s.info().iterations, 0);
  expect_kkt(p, s);
}

TEST(QpSolver, ProjectionOntoSimplexPlaneIsAnalytic) {
  // min ½‖x − a‖² s.t. Σx = 1  =>  x = a − (Σa − 1)/n, y = −(Σa − 1)/n.
  const int n = 7;
  QpProblem p({n, 1, 0});
  Eigen::VectorXd a(n);
  a << 0.3, -1.2, 2.0, 0.7, -0.1, 1.5, 0.0;
  p.H().setIdentity();
  p.g() = -a;
  p.A().setOnes();
  p.b()(0) = 1.0;
  QpSolver s({n, 1, 0});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  const double shift = (a.sum() - 1.0) / n;
  EXPECT_LE((s.x() - (a.array() - shift).matrix()).lpNorm<Eigen::Infinity>(), 1e-13);
  EXPECT_NEAR(s.y()(0), -shift, 1e-13);
  expect_kkt(p, s);
}

TEST(QpSolver, BoxProjectionIsClamp) {
  // H = I: the solution is the projection of −g onto the box, multipliers w = g + x.
  const int n = 6;
  QpProblem p({n, 0, 0});
  p.H().setIdentity();
  p.g() << -3.0, 0.5, 2.0, -0.2, 10.0, -10.0;
  p.x_lower() << -1, -1, -1, -1, -kInf, -2;
  p.x_upper() << 1, 1, 1, 1, 4, kInf;
  QpSolver s({n, 0, 0});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  Eigen::VectorXd expected(n);
  expected << 1.0, -0.5, -1.0, 0.2, -10.0, 10.0;
  EXPECT_LE((s.x() - expected).lpNorm<Eigen::Infinity>(), 1e-14);
  EXPECT_NEAR(s.w()(0), -2.0, 1e-14);  // upper bound active: negative multiplier
  EXPECT_NEAR(s.w()(2), 1.0, 1e-14);   // lower bound active: positive multiplier
  EXPECT_EQ(s.w()(1), 0.0);
  expect_kkt(p, s);
}

TEST(QpSolver, HockSchittkowski35) {
  // HS35: min 9 − 8x1 − 6x2 − 4x3 + 2x1² + 2x2² + x3² + 2x1x2 + 2x1x3, x1 + x2 + 2x3 ≤ 3, x ≥ 0.
  // Solution x = (4/3, 7/9, 4/9), f = 1/9 (Hock & Schittkowski 1981).
  QpProblem p({3, 0, 1});
  p.H() << 4, 2, 2, 2, 4, 0, 2, 0, 2;
  p.g() << -8, -6, -4;
  p.C() << 1, 1, 2;
  p.u()(0) = 3.0;
  p.x_lower().setZero();
  QpSolver s({3, 0, 1});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_NEAR(s.x()(0), 4.0 / 3.0, 1e-12);
  EXPECT_NEAR(s.x()(1), 7.0 / 9.0, 1e-12);
  EXPECT_NEAR(s.x()(2), 4.0 / 9.0, 1e-12);
  EXPECT_NEAR(s.info().objective + 9.0, 1.0 / 9.0, 1e-12);
  expect_kkt(p, s);
}

TEST(QpSolver, SeededRandomProblemsSatisfyKkt) {
  std::mt19937 rng(20140601);
  const int sizes[] = {5, 8, 12, 20, 30, 50, 75, 100};
  const int max_n = 100;
  QpProblem p({max_n, max_n / 2, 2 * max_n});
  QpSolver s({max_n, max_n / 2, 2 * max_n});
  int solved = 0;
  int total_active = 0;
  double worst = 0.0;
  for (int n : sizes) {
    for (int trial = 0; trial < 6; ++trial) {
      const int n_eq = (trial % 3) * n / 6;
      const int n_ineq = n / 2 + trial * n / 4;
      random_problem(rng, n, n_eq, n_ineq, p);
      SCOPED_TRACE(testing::Message() << "n=" << n << " n_eq=" << n_eq << " n_ineq=" << n_ineq);
      ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
      expect_kkt(p, s);
      const Kkt k = kkt_of(p, s);
      worst = std::max({worst, k.stationarity, k.primal, k.dual, k.complementarity});
      total_active += s.info().active_count - n_eq;
      ++solved;
    }
  }
  EXPECT_EQ(solved, 48);
  std::cout << "[ info     ] worst KKT residual over " << solved << " problems: " << worst << "\n";
  RecordProperty("worst_kkt", std::to_string(worst));
  // The random problems do exercise inequality constraints.
  EXPECT_GT(total_active, 200);
}

TEST(QpSolver, WidelyScaledCostWeightsLikeTheWholeBodyQp) {
  // Diagonal weights from 1e-5 (contact wrenches) to 1e4 (CoM slack) as in the L1 cost, forces of
  // O(100): KKT holds to 1e-9 relative to the data scale.
  std::mt19937 rng(2024);
  std::normal_distribution<double> normal(0.0, 1.0);
  QpProblem p({45, 33, 22});
  QpSolver s({45, 33, 22});
  const double weights[] = {1e4, 10.0, 1e-2, 1e-4, 1e-5};
  for (int trial = 0; trial < 10; ++trial) {
    random_problem(rng, 45, 33, 22, p);
    p.H().setZero();
    for (int i = 0; i < 45; ++i) p.H()(i, i) = weights[i % 5];
    p.b() *= 100.0;
    p.l() *= 100.0;
    p.u() *= 100.0;
    p.x_lower() *= 100.0;
    p.x_upper() *= 100.0;
    ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
    const double scale = std::max({1.0, p.b().lpNorm<Eigen::Infinity>(),
                                   (p.H() * s.x()).lpNorm<Eigen::Infinity>()});
    const Kkt k = kkt_of(p, s);
    EXPECT_LE(k.stationarity, 1e-9 * scale);
    EXPECT_LE(k.primal, 1e-9 * scale);
    EXPECT_LE(k.dual, 1e-9 * scale);
    EXPECT_LE(k.complementarity, 1e-9 * scale * scale);
  }
}

TEST(QpSolver, IllConditionedAndTinyDefiniteHessiansAreNotRegularized) {
  // Weights spanning 1e-7…1e4 (condition 1e11), and the same objective scaled by 1e-12 (a
  // uniformly tiny H), are definite: solved directly, KKT to 1e-9 relative to the data.
  std::mt19937 rng(8);
  QpProblem p({20, 3, 10});
  QpSolver s({20, 3, 10});
  for (const double objective_scale : {1.0, 1e-12}) {
    random_problem(rng, 20, 3, 10, p);
    p.H().setZero();
    for (int i = 0; i < 20; ++i) p.H()(i, i) = 1e4 * std::pow(10.0, -11.0 * i / 19.0);
    p.H() *= objective_scale;
    p.g() *= objective_scale;
    ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
    EXPECT_FALSE(s.info().regularized);
    const Kkt k = kkt_of(p, s);
    const double scale = p.g().lpNorm<Eigen::Infinity>();
    EXPECT_LE(k.stationarity, 1e-9 * scale);
    EXPECT_LE(k.primal, 1e-9);
    EXPECT_LE(k.dual, 1e-9 * scale);
  }
}

TEST(QpSolver, InfeasibleProblemsAreReported) {
  QpSolver s({4, 3, 4});
  QpProblem p({4, 0, 2});
  p.H().setIdentity();
  // x0 + x1 ≥ 2 and x0 + x1 ≤ 1.
  p.C() << 1, 1, 0, 0, 1, 1, 0, 0;
  p.l()(0) = 2.0;
  p.u()(1) = 1.0;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInfeasible);

  // Equalities fix x0 = 1 while a bound demands x0 ≤ 0.
  QpProblem q({4, 1, 0});
  q.H().setIdentity();
  q.A() << 1, 0, 0, 0;
  q.b() << 1;
  q.x_upper()(0) = 0.0;
  EXPECT_EQ(s.solve(q, {}), QpStatus::kInfeasible);

  // Crossed two-sided row l > u and crossed bounds.
  QpProblem r({4, 0, 1});
  r.H().setIdentity();
  r.C() << 1, 2, 3, 4;
  r.l()(0) = 1.0;
  r.u()(0) = 0.0;
  EXPECT_EQ(s.solve(r, {}), QpStatus::kInfeasible);
  r.l()(0) = -kInf;
  r.x_lower()(3) = 2.0;
  r.x_upper()(3) = 1.0;
  EXPECT_EQ(s.solve(r, {}), QpStatus::kInfeasible);

  // Seeded random problems made infeasible by a pair of contradicting rows.
  std::mt19937 rng(7);
  QpProblem big({40, 10, 42});
  QpSolver bs({40, 10, 42});
  for (int trial = 0; trial < 10; ++trial) {
    random_problem(rng, 40, 10, 40, big);
    ASSERT_TRUE(big.resize({40, 10, 42}));
    Eigen::VectorXd c = Eigen::VectorXd::LinSpaced(40, -1.0, 1.0);
    c(trial) += 0.5;
    big.C().row(40) = c.transpose();
    big.C().row(41) = 2.0 * c.transpose();
    big.l()(40) = 1.0;  // c x ≥ 1
    big.l()(41) = -kInf;
    big.u()(41) = 1.5;  // 2 c x ≤ 1.5
    big.u()(40) = kInf;
    EXPECT_EQ(bs.solve(big, {}), QpStatus::kInfeasible);
  }
}

TEST(QpSolver, DependentEqualitiesAreDroppedWhenConsistentElseInfeasible) {
  QpProblem p({4, 3, 0});
  p.H().setIdentity();
  p.g() << 1, 2, 3, 4;
  p.A() << 1, 1, 0, 0,  //
      0, 0, 1, 1,       //
      2, 2, 3, 3;       // = 2·row0 + 3·row1
  p.b() << 1, 2, 8;     // consistent: 2·1 + 3·2
  QpSolver s({4, 3, 0});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_EQ(s.info().redundant_equalities, 1);
  EXPECT_NEAR(s.x()(0) + s.x()(1), 1.0, 1e-13);
  EXPECT_NEAR(s.x()(2) + s.x()(3), 2.0, 1e-13);
  expect_kkt(p, s);

  p.b()(2) = 8.5;  // inconsistent
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInfeasible);

  // A zero row with zero right-hand side is redundant, with non-zero rhs infeasible.
  p.A().row(2).setZero();
  p.b()(2) = 0.0;
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_EQ(s.info().redundant_equalities, 1);
  p.b()(2) = 1e-3;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInfeasible);

  // More equalities than variables, consistent (n = 2, 3 rows of rank 2).
  QpProblem q({2, 3, 0});
  q.H().setIdentity();
  q.A() << 1, 0, 0, 1, 1, 1;
  q.b() << 0.25, 0.5, 0.75;
  QpSolver s2({2, 3, 0});
  ASSERT_EQ(s2.solve(q, {}), QpStatus::kOptimal);
  EXPECT_NEAR(s2.x()(0), 0.25, 1e-14);
  EXPECT_NEAR(s2.x()(1), 0.5, 1e-14);
  expect_kkt(q, s2);
}

TEST(QpSolver, DegenerateVertexWithDependentActiveConstraints) {
  // The optimum (0.5, 0.5) of min ½‖x − (2, 2)‖² lies on five constraints whose normals are
  // dependent: x0 + x1 ≤ 1 (twice), x0 ≤ 0.5 (row), 2x0 + 2x1 ≤ 2, x1 ≤ 0.5 (bound).
  QpProblem p({2, 0, 4});
  p.H().setIdentity();
  p.g() << -2, -2;
  p.C() << 1, 1, 1, 1, 1, 0, 2, 2;
  p.u() << 1, 1, 0.5, 2;
  p.x_upper()(1) = 0.5;
  QpSolver s({2, 0, 4});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_NEAR(s.x()(0), 0.5, 1e-13);
  EXPECT_NEAR(s.x()(1), 0.5, 1e-13);
  EXPECT_LE(s.info().active_count, 2);
  expect_kkt(p, s);
}

TEST(QpSolver, EmptyConstraintSetsAndZeroVariables) {
  QpProblem p({3, 2, 2});
  ASSERT_TRUE(p.resize({3, 0, 0}));
  p.H().setIdentity();
  p.g() << 1, 2, 3;
  QpSolver s({3, 2, 2});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_NEAR(s.x()(2), -3.0, 1e-15);

  // n = 0: feasibility of constant rows only.
  ASSERT_TRUE(p.resize({0, 1, 1}));
  p.b()(0) = 0.0;
  p.l()(0) = -1.0;
  p.u()(0) = 1.0;
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_EQ(s.info().objective, 0.0);
  p.l()(0) = 0.5;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInfeasible);
}

TEST(QpSolver, InvalidInputGetsDefinedStatus) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  QpProblem p({3, 1, 1});
  QpSolver s({3, 1, 1});
  auto reset = [&p]() {
    p.set_zero();
    p.H().setIdentity();
    p.A() << 1, 1, 1;
    p.C() << 1, -1, 0;
    p.u()(0) = 1.0;
  };
  reset();
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  p.H()(1, 1) = nan;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInvalidInput);
  reset();
  p.g()(2) = kInf;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInvalidInput);
  reset();
  p.A()(0, 1) = nan;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInvalidInput);
  reset();
  p.b()(0) = -kInf;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInvalidInput);
  reset();
  p.C()(0, 0) = kInf;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInvalidInput);
  reset();
  p.l()(0) = nan;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInvalidInput);
  reset();
  p.x_upper()(0) = nan;
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInvalidInput);
  reset();
  p.H()(0, 1) = 0.5;  // not symmetric
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInvalidInput);
  reset();
  p.l()(0) = kInf;  // C x ≥ +inf
  EXPECT_EQ(s.solve(p, {}), QpStatus::kInfeasible);
  reset();
  p.H()(2, 2) = -1.0;  // indefinite
  EXPECT_EQ(s.solve(p, {}), QpStatus::kNonConvex);

  // A problem larger than the solver's maximum.
  QpProblem big({4, 1, 1});
  big.H().setIdentity();
  EXPECT_EQ(s.solve(big, {}), QpStatus::kInvalidInput);
  // The solver still works afterwards.
  reset();
  EXPECT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_FALSE(p.resize({4, 1, 1}));
}

TEST(QpSolver, IterationCapStopsTheSolve) {
  std::mt19937 rng(3);
  QpProblem p({30, 5, 40});
  random_problem(rng, 30, 5, 40, p);
  QpSolver s({30, 5, 40});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  ASSERT_GT(s.info().iterations, 2);
  QpSettings capped;
  capped.max_iterations = 2;
  EXPECT_EQ(s.solve(p, capped), QpStatus::kIterationLimit);
  EXPECT_EQ(s.info().iterations, 2);
}

TEST(QpSolver, WarmStartGivesSameSolutionInFewerIterations) {
  std::mt19937 rng(42);
  std::normal_distribution<double> normal(0.0, 1.0);
  QpProblem p({50, 30, 50});
  QpSolver cold({50, 30, 50});
  QpSolver warm({50, 30, 50});
  QpSettings warm_settings;
  warm_settings.warm_start = true;
  int cold_iterations = 0;
  int warm_iterations = 0;
  for (int trial = 0; trial < 10; ++trial) {
    random_problem(rng, 50, 30, 50, p);
    ASSERT_EQ(warm.solve(p, {}), QpStatus::kOptimal);
    // Next "control cycle": slightly changed gradient and bounds.
    for (int i = 0; i < 50; ++i) p.g()(i) += 0.3 * normal(rng);
    ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
    ASSERT_EQ(warm.solve(p, warm_settings), QpStatus::kOptimal);
    EXPECT_LE((cold.x() - warm.x()).lpNorm<Eigen::Infinity>(), 1e-9);
    // The warm set was used: re-added to a fresh factorisation, or (same working set) solved on
    // it directly or on the previous solve's factorisation.
    EXPECT_TRUE(warm.info().warm_start_adds > 0 || warm.info().previous_factor_used ||
                warm.info().working_set_factored);
    expect_kkt(p, warm);
    cold_iterations += cold.info().iterations;
    warm_iterations += warm.info().iterations;
  }
  std::cout << "[ info     ] iterations over 10 problems: cold " << cold_iterations << ", warm "
            << warm_iterations << "\n";
  EXPECT_LT(warm_iterations, cold_iterations / 4);
}

TEST(QpSolver, WarmStartFromWrongActiveSetStillOptimal) {
  std::mt19937 rng(11);
  QpProblem p({20, 4, 30});
  QpSolver s({20, 4, 30});
  QpSolver ref({20, 4, 30});
  random_problem(rng, 20, 4, 30, p);
  // Every side of every row as warm start: most are wrong (inconsistent or wrong-sign).
  std::vector<ActiveConstraint> guess;
  for (int i = 0; i < 18; ++i) guess.push_back({(i % 2) ? ActiveKind::kLower : ActiveKind::kUpper, i});
  guess.push_back({ActiveKind::kBoundLower, 99});  // out of range: ignored
  guess.push_back({ActiveKind::kLower, -3});       // negative: ignored
  const std::vector<ActiveConstraint> too_many(21, ActiveConstraint{ActiveKind::kLower, 0});
  EXPECT_FALSE(s.set_warm_start(too_many));  // more than n_max entries
  ASSERT_TRUE(s.set_warm_start(guess));
  QpSettings settings;
  settings.warm_start = true;
  ASSERT_EQ(s.solve(p, settings), QpStatus::kOptimal);
  ASSERT_EQ(ref.solve(p, {}), QpStatus::kOptimal);
  EXPECT_LE((s.x() - ref.x()).lpNorm<Eigen::Infinity>(), 1e-9);
  expect_kkt(p, s);
}

// Warm start on the previous working set (issue 17): consecutive control cycles change every
// matrix a little; the warm solve must give the cold optimum without the dual method, either by
// factoring the working set's KKT system directly (default, H changed) or by refinement on the
// previous solve's factorisation (warm_working_set_factor = false).
void nearby_problems_on_the_previous_working_set(bool factor_working_set) {
  SCOPED_TRACE(factor_working_set ? "working set factored" : "refined on the previous factor");
  std::mt19937 rng(2024);
  std::normal_distribution<double> normal(0.0, 1.0);
  QpProblem p({40, 12, 40});
  QpSolver warm({40, 12, 40});
  QpSolver cold({40, 12, 40});
  QpSettings settings;
  settings.warm_start = true;
  settings.warm_working_set_factor = factor_working_set;
  settings.warm_refine_first = false;  // each path on its own
  int on_previous = 0;
  int cycles = 0;
  for (int trial = 0; trial < 4; ++trial) {
    random_problem(rng, 40, 12, 40, p);
    ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
    for (int cycle = 0; cycle < 10; ++cycle) {
      // Relative changes of 1e-5 in H (kept symmetric), g, A, b, C and the row bounds.
      Eigen::MatrixXd dh(40, 40);
      for (int j = 0; j < 40; ++j) {
        for (int i = 0; i < 40; ++i) dh(i, j) = 1e-5 * normal(rng);
      }
      p.H() += 0.5 * (dh + dh.transpose()) / 40.0;
      for (int i = 0; i < 40; ++i) p.g()(i) += 1e-5 * normal(rng);
      for (int r = 0; r < 12; ++r) {
        for (int j = 0; j < 40; ++j) p.A()(r, j) *= 1.0 + 1e-5 * normal(rng);
        p.b()(r) += 1e-5 * normal(rng);
      }
      for (int r = 0; r < 40; ++r) {
        for (int j = 0; j < 40; ++j) p.C()(r, j) *= 1.0 + 1e-5 * normal(rng);
        const double shift = 1e-5 * normal(rng);
        p.l()(r) += shift;
        p.u()(r) += shift;
      }
      ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
      ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
      EXPECT_LE((warm.x() - cold.x()).lpNorm<Eigen::Infinity>(),
                1e-10 * (1.0 + cold.x().lpNorm<Eigen::Infinity>()));
      EXPECT_NEAR(warm.info().objective, cold.info().objective,
                  1e-11 * (1.0 + std::abs(cold.info().objective)));
      EXPECT_LE((warm.z() - cold.z()).lpNorm<Eigen::Infinity>(),
                1e-8 * (1.0 + cold.z().lpNorm<Eigen::Infinity>()));
      expect_kkt(p, warm);
      // Exactly one of the two paths, the one the setting selects.
      EXPECT_FALSE(warm.info().previous_factor_used && warm.info().working_set_factored);
      if (factor_working_set) {
        EXPECT_FALSE(warm.info().previous_factor_used);
        on_previous += warm.info().working_set_factored;
      } else {
        EXPECT_FALSE(warm.info().working_set_factored);
        on_previous += warm.info().previous_factor_used;
      }
      if (warm.info().previous_factor_used || warm.info().working_set_factored) {
        EXPECT_EQ(warm.info().iterations, 0);
        EXPECT_EQ(warm.info().warm_start_adds, 0);
        EXPECT_LE(warm.info().refinement_steps, settings.warm_refinement_steps);
      }
      ++cycles;
    }
  }
  std::cout << "[ info     ] solved on the previous working set: " << on_previous << " of "
            << cycles << "\n";
  // The direct solve applies whenever the working set stays optimal; the refinement also needs
  // the data to stay close to the factored problem.
  EXPECT_GE(on_previous, factor_working_set ? cycles * 9 / 10 : cycles * 3 / 4);
  // Disabled by the setting: the full warm-started solve, same optimum.
  settings.warm_refinement_steps = 0;
  p.g()(0) += 1e-6;
  ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
  EXPECT_FALSE(warm.info().previous_factor_used);
  EXPECT_FALSE(warm.info().working_set_factored);
  ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
  EXPECT_LE((warm.x() - cold.x()).lpNorm<Eigen::Infinity>(), 1e-10 * (1.0 + cold.x().lpNorm<Eigen::Infinity>()));
}

TEST(QpSolver, WarmStartOnNearbyProblemsFactorsThePreviousWorkingSetAndMatchesCold) {
  nearby_problems_on_the_previous_working_set(true);
}

TEST(QpSolver, WarmStartOnNearbyProblemsRefinesOnThePreviousFactorAndMatchesCold) {
  nearby_problems_on_the_previous_working_set(false);
}

// A changed H with the working set unchanged (equality rows only): the warm solve refines on the
// last dual solve's factorisation first while that converges, falls back to the direct working-set
// solve when it does not, and refines first again after the next dual solve.
TEST(QpSolver, WarmStartRefinesFirstWhileThatConvergesElseFactorsTheWorkingSet) {
  std::mt19937 rng(4711);
  std::normal_distribution<double> normal(0.0, 1.0);
  QpProblem p({16, 5, 0});
  random_problem(rng, 16, 5, 0, p);
  p.x_lower().setConstant(-kInf);
  p.x_upper().setConstant(kInf);
  QpSolver warm({16, 5, 0});
  QpSolver cold({16, 5, 0});
  QpSettings settings;
  settings.warm_start = true;
  // The refinement works on the J = L⁻ᵀQ of a dual solve; equalities first would solve this
  // equality-only problem without forming J (EqualitiesFirstMatchesTheDualMethod).
  settings.equalities_first = false;
  const auto solve_and_compare = [&] {
    ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
    ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
    EXPECT_LE((warm.x() - cold.x()).lpNorm<Eigen::Infinity>(), 1e-10 * (1.0 + cold.x().lpNorm<Eigen::Infinity>()));
    EXPECT_NEAR(warm.info().objective, cold.info().objective, 1e-11 * (1.0 + std::abs(cold.info().objective)));
    expect_kkt(p, warm);
  };
  const auto perturb_h = [&](double size) {
    Eigen::MatrixXd d(16, 16);
    for (int j = 0; j < 16; ++j) {
      for (int i = 0; i < 16; ++i) d(i, j) = size * normal(rng);
    }
    p.H() += d * d.transpose();  // stays positive definite
  };
  ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);  // dual solve
  perturb_h(1e-6);
  solve_and_compare();
  EXPECT_TRUE(warm.info().previous_factor_used);
  EXPECT_FALSE(warm.info().working_set_factored);
  EXPECT_LE(warm.info().refinement_steps, settings.warm_refinement_steps);
  // H far from the factored one: the refinement does not converge, the working set is factored.
  perturb_h(1.0);
  solve_and_compare();
  EXPECT_FALSE(warm.info().previous_factor_used);
  EXPECT_TRUE(warm.info().working_set_factored);
  perturb_h(1e-6);
  solve_and_compare();
  EXPECT_FALSE(warm.info().previous_factor_used);
  EXPECT_TRUE(warm.info().working_set_factored);
  // A dual solve refreshes the factorisation: the next nearby problem is refined again.
  warm.invalidate_factorization();
  ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
  EXPECT_FALSE(warm.info().previous_factor_used || warm.info().working_set_factored);
  perturb_h(1e-6);
  solve_and_compare();
  EXPECT_TRUE(warm.info().previous_factor_used);
  EXPECT_FALSE(warm.info().working_set_factored);
}

// Equalities first (the equality-constrained solution by a direct KKT factorisation, J formed only
// when an inequality or bound is violated there) against the dual method's equality phase: the
// same optimum on problems where nothing is violated at the equality solution (J never formed),
// where the main loop has to run (J formed from the QR), with bounds, and after it a warm solve
// with hessian_unchanged (whose refinement needs J: one full solve forms it, then it refines).
TEST(QpSolver, EqualitiesFirstMatchesTheDualMethod) {
  std::mt19937 rng(8086);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int nothing_violated = 0;
  int main_loop_ran = 0;
  for (int trial = 0; trial < 24; ++trial) {
    const int n = 10 + 3 * trial;
    const int n_eq = n / 3;
    const int n_ineq = trial % 3 == 0 ? 0 : n;
    QpProblem p({n, n_eq, n_ineq});
    random_problem(rng, n, n_eq, n_ineq, p);
    if (trial % 4 == 1) {
      // Loose rows: the equality solution violates nothing.
      p.l().array() -= 1e3;
      p.u().array() += 1e3;
      p.x_lower().setConstant(-kInf);
      p.x_upper().setConstant(kInf);
    }
    QpSolver direct({n, n_eq, n_ineq});
    QpSolver dual({n, n_eq, n_ineq});
    QpSettings off;
    off.equalities_first = false;
    ASSERT_EQ(dual.solve(p, off), QpStatus::kOptimal) << trial;
    ASSERT_EQ(direct.solve(p, {}), QpStatus::kOptimal) << trial;
    const double scale = 1.0 + dual.x().lpNorm<Eigen::Infinity>();
    EXPECT_LE((direct.x() - dual.x()).lpNorm<Eigen::Infinity>(), 1e-9 * scale) << trial;
    EXPECT_NEAR(direct.info().objective, dual.info().objective,
                1e-10 * (1.0 + std::abs(dual.info().objective))) << trial;
    EXPECT_EQ(direct.info().active_count, dual.info().active_count) << trial;
    expect_kkt(p, direct);
    if (direct.info().iterations == 0 && direct.info().active_count == n_eq) ++nothing_violated;
    if (direct.info().iterations > 0) ++main_loop_ran;
    // Warm with hessian_unchanged and a new gradient: still the cold optimum.
    QpSettings warm;
    warm.warm_start = true;
    warm.hessian_unchanged = true;
    for (int k = 0; k < n; ++k) p.g()(k) += 0.01 * (unit(rng) - 0.5);
    for (int round = 0; round < 2; ++round) {
      ASSERT_EQ(direct.solve(p, warm), QpStatus::kOptimal) << trial;
      ASSERT_EQ(dual.solve(p, off), QpStatus::kOptimal) << trial;
      EXPECT_LE((direct.x() - dual.x()).lpNorm<Eigen::Infinity>(), 1e-9 * scale) << trial;
      expect_kkt(p, direct);
    }
  }
  EXPECT_GE(nothing_violated, 4);
  EXPECT_GE(main_loop_ran, 8);
}

// Dependent equality rows: equalities first gives way to the dual method, which drops the
// consistent duplicate (same result as with equalities_first off).
TEST(QpSolver, EqualitiesFirstLeavesDependentRowsToTheDualMethod) {
  std::mt19937 rng(6502);
  QpProblem p({14, 4, 6});
  random_problem(rng, 14, 4, 6, p);
  p.A().row(3) = 2.0 * p.A().row(1);
  p.b()(3) = 2.0 * p.b()(1);
  QpSolver direct({14, 4, 6});
  QpSolver dual({14, 4, 6});
  QpSettings off;
  off.equalities_first = false;
  ASSERT_EQ(direct.solve(p, {}), QpStatus::kOptimal);
  ASSERT_EQ(dual.solve(p, off), QpStatus::kOptimal);
  EXPECT_EQ(direct.info().redundant_equalities, 1);
  EXPECT_LE((direct.x() - dual.x()).lpNorm<Eigen::Infinity>(), 1e-9 * (1.0 + dual.x().lpNorm<Eigen::Infinity>()));
  expect_kkt(p, direct);
  p.b()(3) += 1.0;  // inconsistent now
  EXPECT_EQ(direct.solve(p, {}), QpStatus::kInfeasible);
}

// Two equality rows that become identical: the previous working set is not regular any more. The
// direct working-set solve must notice it (the QR's dependency test) and leave the problem to the
// dual method, which drops the consistent duplicate.
TEST(QpSolver, WarmStartOnAWorkingSetThatBecameDependentFallsBackToTheDualMethod) {
  // Equality rows only: the working set is the same in every solve, so only the dependency
  // decides between the direct solve and the dual method.
  std::mt19937 rng(5150);
  QpProblem p({12, 3, 0});
  random_problem(rng, 12, 3, 0, p);
  p.x_lower().setConstant(-kInf);
  p.x_upper().setConstant(kInf);
  QpSolver warm({12, 3, 0});
  QpSolver cold({12, 3, 0});
  QpSettings settings;
  settings.warm_start = true;
  settings.warm_refine_first = false;  // the direct solve's dependency test
  ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
  ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
  EXPECT_TRUE(warm.info().working_set_factored);  // the same problem: the direct solve applies
  EXPECT_EQ(warm.info().redundant_equalities, 0);
  // Row 2 = row 1 up to 1e-13 relative: dependent by the solver's test (dependency_tol 1e-10),
  // but a QR without that test would still find a regular, finite, wildly scaled system.
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int j = 0; j < 12; ++j) p.A()(2, j) = p.A()(1, j) * (1.0 + 1e-13 * normal(rng));
  p.b()(2) = p.b()(1);
  p.H()(0, 0) += 1e-3;  // H changed too (not hessian_unchanged)
  ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
  ASSERT_EQ(cold.info().redundant_equalities, 1);
  ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
  EXPECT_FALSE(warm.info().working_set_factored);
  EXPECT_FALSE(warm.info().previous_factor_used);
  EXPECT_EQ(warm.info().redundant_equalities, 1);
  EXPECT_LE((warm.x() - cold.x()).lpNorm<Eigen::Infinity>(),
            1e-10 * (1.0 + cold.x().lpNorm<Eigen::Infinity>()));
  EXPECT_LE((warm.y() - cold.y()).lpNorm<Eigen::Infinity>(),
            1e-8 * (1.0 + cold.y().lpNorm<Eigen::Infinity>()));
  expect_kkt(p, warm);
}

// min ½‖x − t‖² s.t. x0 + x1 + x2 = 1, C: x0 ≤ 0.6, bound x1 ≥ 0: the working set of one cycle is
// wrong for the next (an active row and bound become inactive, then violated again).
TEST(QpSolver, WarmStartWhenTheWorkingSetChangesStillReachesTheOptimum) {
  QpProblem p({3, 1, 1});
  p.set_zero();
  p.H().setIdentity();
  p.A().row(0).setOnes();
  p.b()(0) = 1.0;
  p.C()(0, 0) = 1.0;
  p.u()(0) = 0.6;
  p.x_lower()(1) = 0.0;
  QpSolver warm({3, 1, 1});
  QpSolver cold({3, 1, 1});
  QpSettings settings;
  settings.warm_start = true;
  settings.warm_refine_first = false;  // the direct working-set solve
  const auto check = [&](const Eigen::Vector3d& t, int expected_active) {
    SCOPED_TRACE(t.transpose());
    p.g() = -t;
    ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
    ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
    EXPECT_LE((warm.x() - cold.x()).lpNorm<Eigen::Infinity>(), 1e-14);
    EXPECT_NEAR(warm.info().objective, cold.info().objective, 1e-14);
    EXPECT_EQ(warm.info().active_count, expected_active);
    expect_kkt(p, warm, 1e-13);
  };
  // x = (0.6, 0, 0.4): row and bound active.
  check({2.0, -1.0, 0.0}, 3);
  // Same working set, nearby data: solved on that working set without the dual method.
  check({2.1, -1.1, 0.05}, 3);
  EXPECT_TRUE(warm.info().working_set_factored);
  // The row's and the bound's multipliers would be negative now: both must leave the set.
  check({0.2, 0.3, 0.1}, 1);
  EXPECT_FALSE(warm.info().previous_factor_used || warm.info().working_set_factored);
  EXPECT_NEAR(warm.x()(0), 0.2 + 0.4 / 3.0, 1e-14);
  // On the new (equality-only) set, the unconstrained-by-rows point violates the row again.
  check({3.0, 0.3, 0.1}, 2);
  EXPECT_FALSE(warm.info().previous_factor_used || warm.info().working_set_factored);
  EXPECT_NEAR(warm.x()(0), 0.6, 1e-14);
  // An active side that becomes infinite is no constraint any more (the bound takes over).
  p.u()(0) = kInf;
  check({3.0, 0.3, 0.1}, 2);
  EXPECT_FALSE(warm.info().previous_factor_used || warm.info().working_set_factored);
  EXPECT_NEAR(warm.x()(0), 1.95, 1e-14);
  EXPECT_EQ(warm.x()(1), 0.0);
}

// The warm start on the previous factorisation must not hide a Hessian that became indefinite, a
// factorisation of another working set (set_warm_start) or a changed problem size.
TEST(QpSolver, WarmStartOnThePreviousFactorKeepsTheResultsOfAColdSolve) {
  QpSettings settings;
  settings.warm_start = true;
  settings.warm_refine_first = false;  // the direct working-set solve where H changed
  {
    // x0 = 1 fixed by an equality; H(0,0) becomes −1e-2: the working-set system stays regular
    // (x0 is constrained), but the problem is not convex any more.
    QpProblem p({3, 1, 0});
    p.set_zero();
    p.H().diagonal() << 1e-3, 1.0, 1.0;
    p.g() << 0.5, -1.0, 2.0;
    p.A()(0, 0) = 1.0;
    p.b()(0) = 1.0;
    QpSolver s({3, 1, 0});
    ASSERT_EQ(s.solve(p, settings), QpStatus::kOptimal);
    p.H()(0, 0) = -1e-2;
    QpSolver cold({3, 1, 0});
    EXPECT_EQ(cold.solve(p, {}), QpStatus::kNonConvex);
    EXPECT_EQ(s.solve(p, settings), QpStatus::kNonConvex);
    EXPECT_FALSE(s.info().previous_factor_used || s.info().working_set_factored);
  }
  std::mt19937 rng(99);
  QpProblem p({20, 5, 20});
  random_problem(rng, 20, 5, 20, p);
  QpSolver s({20, 5, 20});
  QpSolver cold({20, 5, 20});
  ASSERT_EQ(s.solve(p, settings), QpStatus::kOptimal);
  ASSERT_EQ(s.solve(p, settings), QpStatus::kOptimal);
  EXPECT_TRUE(s.info().working_set_factored);
  {
    // Refined on the previous factor instead: the same problem is exact without refinement.
    QpSolver r({20, 5, 20});
    QpSettings refine = settings;
    refine.warm_working_set_factor = false;
    ASSERT_EQ(r.solve(p, refine), QpStatus::kOptimal);
    ASSERT_EQ(r.solve(p, refine), QpStatus::kOptimal);
    EXPECT_TRUE(r.info().previous_factor_used);
    EXPECT_EQ(r.info().refinement_steps, 0);
  }
  // A caller-given warm set was not factored by the last solve.
  const std::vector<ActiveConstraint> set(s.active_set().begin(), s.active_set().end());
  ASSERT_TRUE(s.set_warm_start(set));
  ASSERT_EQ(s.solve(p, settings), QpStatus::kOptimal);
  EXPECT_FALSE(s.info().previous_factor_used || s.info().working_set_factored);
  s.invalidate_factorization();
  ASSERT_EQ(s.solve(p, settings), QpStatus::kOptimal);
  EXPECT_FALSE(s.info().previous_factor_used || s.info().working_set_factored);
  // H changes (solved on the previous factor, H factored only as the definiteness test), then the
  // caller reports it unchanged: the solver must not reuse the factor of the older H.
  p.H() *= 1.001;
  ASSERT_EQ(s.solve(p, settings), QpStatus::kOptimal);
  EXPECT_TRUE(s.info().working_set_factored);
  EXPECT_FALSE(s.info().factorization_reused);
  QpSettings reuse;
  reuse.hessian_unchanged = true;
  p.g()(0) += 0.5;
  ASSERT_EQ(s.solve(p, reuse), QpStatus::kOptimal);
  ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
  EXPECT_LE((s.x() - cold.x()).lpNorm<Eigen::Infinity>(), 1e-12 * (1.0 + cold.x().lpNorm<Eigen::Infinity>()));
  // With an unchanged H a warm solve skips the factorisation altogether.
  reuse.warm_start = true;
  p.g()(1) += 1e-4;
  ASSERT_EQ(s.solve(p, reuse), QpStatus::kOptimal);
  EXPECT_TRUE(s.info().previous_factor_used);
  EXPECT_TRUE(s.info().factorization_reused);
  ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
  EXPECT_LE((s.x() - cold.x()).lpNorm<Eigen::Infinity>(), 1e-12 * (1.0 + cold.x().lpNorm<Eigen::Infinity>()));
  // Another size: the previous factorisation does not apply.
  ASSERT_TRUE(p.resize({20, 4, 20}));
  ASSERT_EQ(s.solve(p, settings), QpStatus::kOptimal);
  EXPECT_FALSE(s.info().previous_factor_used || s.info().working_set_factored);
  ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
  EXPECT_LE((s.x() - cold.x()).lpNorm<Eigen::Infinity>(), 1e-10 * (1.0 + cold.x().lpNorm<Eigen::Infinity>()));
}

TEST(QpSolver, ReusedFactorizationMatchesFreshSolve) {
  std::mt19937 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  QpProblem p({20, 2, 10});
  random_problem(rng, 20, 2, 10, p);
  QpSolver s({20, 2, 10});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  QpSettings reuse;
  reuse.hessian_unchanged = true;
  reuse.warm_start = true;
  for (int k = 0; k < 5; ++k) {
    for (int i = 0; i < 20; ++i) p.g()(i) = 3.0 * normal(rng);
    ASSERT_EQ(s.solve(p, reuse), QpStatus::kOptimal);
    EXPECT_TRUE(s.info().factorization_reused);
    QpSolver fresh({20, 2, 10});
    ASSERT_EQ(fresh.solve(p, {}), QpStatus::kOptimal);
    EXPECT_LE((s.x() - fresh.x()).lpNorm<Eigen::Infinity>(), 1e-10);
  }
  // A different n forces a refactorisation even when the flag is set.
  ASSERT_TRUE(p.resize({19, 2, 10}));
  ASSERT_EQ(s.solve(p, reuse), QpStatus::kOptimal);
  EXPECT_FALSE(s.info().factorization_reused);
}

TEST(QpSolver, ChangingSizesBetweenSolves) {
  // Like the whole-body QP switching between single and double support.
  std::mt19937 rng(9);
  QpProblem p({60, 36, 60});
  QpSolver s({60, 36, 60});
  QpSettings warm;
  warm.warm_start = true;
  const QpDimensions seq[] = {{44, 24, 36}, {50, 30, 52}, {44, 24, 36}, {60, 36, 60}, {10, 0, 0}};
  for (const QpDimensions& d : seq) {
    random_problem(rng, d.n, d.n_eq, d.n_ineq, p);
    ASSERT_EQ(s.solve(p, warm), QpStatus::kOptimal);
    expect_kkt(p, s);
    QpSolver fresh(d);
    QpProblem exact(d);
    exact.H() = p.H();
    exact.g() = p.g();
    exact.A() = p.A();
    exact.b() = p.b();
    exact.C() = p.C();
    exact.l() = p.l();
    exact.u() = p.u();
    exact.x_lower() = p.x_lower();
    exact.x_upper() = p.x_upper();
    ASSERT_EQ(fresh.solve(exact, {}), QpStatus::kOptimal);
    EXPECT_LE((s.x() - fresh.x()).lpNorm<Eigen::Infinity>(), 1e-9);
  }
}

TEST(QpSolver, LinearProgramViaProximalIterations) {
  // H = 0: min −x0 − x1 s.t. x0 + 2x1 ≤ 4, 3x0 + x1 ≤ 6, x ≥ 0 -> x = (1.6, 1.2), f = −2.8.
  QpProblem p({2, 0, 2});
  p.g() << -1, -1;
  p.C() << 1, 2, 3, 1;
  p.u() << 4, 6;
  p.x_lower().setZero();
  QpSolver s({2, 0, 2});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_TRUE(s.info().regularized);
  EXPECT_GT(s.info().proximal_iterations, 1);
  EXPECT_NEAR(s.x()(0), 1.6, 1e-12);
  EXPECT_NEAR(s.x()(1), 1.2, 1e-12);
  EXPECT_NEAR(s.info().objective, -2.8, 1e-12);
  EXPECT_NEAR(s.z()(0), -0.4, 1e-9);  // dual of the LP
  EXPECT_NEAR(s.z()(1), -0.2, 1e-9);
  expect_kkt(p, s);
}

TEST(QpSolver, SemidefiniteHockSchittkowski53) {
  // HS53: min (x1−x2)² + (x2+x3−2)² + (x4−1)² + (x5−1)², rank-4 Hessian, 3 equalities, −10 ≤ x ≤ 10.
  // x* = (−33, 11, 27, −5, 11)/43, f* = 176/43 (Hock & Schittkowski 1981).
  QpProblem p({5, 3, 0});
  p.H() << 2, -2, 0, 0, 0,  //
      -2, 4, 2, 0, 0,       //
      0, 2, 2, 0, 0,        //
      0, 0, 0, 2, 0,        //
      0, 0, 0, 0, 2;
  p.g() << 0, -4, -4, -2, -2;
  p.A() << 1, 3, 0, 0, 0,  //
      0, 0, 1, 1, -2,      //
      0, 1, 0, 0, -1;
  p.b().setZero();
  p.x_lower().setConstant(-10.0);
  p.x_upper().setConstant(10.0);
  QpSolver s({5, 3, 0});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_TRUE(s.info().regularized);
  Eigen::VectorXd expected(5);
  expected << -33, 11, 27, -5, 11;
  expected /= 43.0;
  EXPECT_LE((s.x() - expected).lpNorm<Eigen::Infinity>(), 1e-9);
  EXPECT_NEAR(s.info().objective + 6.0, 176.0 / 43.0, 1e-9);
  expect_kkt(p, s);
}

TEST(QpSolver, RandomSemidefiniteProblemsSatisfyKktOfUnregularizedProblem) {
  std::mt19937 rng(1234);
  std::normal_distribution<double> normal(0.0, 1.0);
  QpProblem p({30, 5, 30});
  QpSolver s({30, 5, 30});
  for (int trial = 0; trial < 8; ++trial) {
    const int n = 10 + 2 * trial;
    random_problem(rng, n, 3, n, p, 0.0);
    // Rank-deficient H = MᵀM with rank n/2; all variables boxed so the problem is bounded.
    Eigen::MatrixXd M(n / 2, n);
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < n / 2; ++i) M(i, j) = normal(rng);
    }
    p.H() = M.transpose() * M;
    for (int j = 0; j < n; ++j) {
      p.x_lower()(j) = std::min(p.x_lower()(j), -5.0);
      p.x_upper()(j) = std::max(p.x_upper()(j), 5.0);
    }
    SCOPED_TRACE(testing::Message() << "n=" << n);
    ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
    EXPECT_TRUE(s.info().regularized);
    expect_kkt(p, s);
  }
}

TEST(QpSolver, UnboundedSemidefiniteProblemTerminates) {
  // min −x0 with x0 free: no minimum. Must end with a defined non-optimal status.
  QpProblem p({2, 0, 0});
  p.g() << -1, 0;
  p.H()(1, 1) = 1.0;
  QpSolver s({2, 0, 0});
  QpSettings settings;
  settings.max_proximal_iterations = 50;
  EXPECT_EQ(s.solve(p, settings), QpStatus::kIterationLimit);
}

TEST(QpSolver, HighlyDegenerateRandomVerticesSatisfyKkt) {
  // Many rows pass exactly through x*, duplicates and l = u rows included, and −g points out of
  // the feasible cone so that a degenerate subset is active at the optimum x*.
  std::mt19937 rng(31337);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  QpProblem p({25, 3, 80});
  QpSolver s({25, 3, 80});
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 10 + trial % 15;
    const int m = 2 * n + 10;
    ASSERT_TRUE(p.resize({n, 3, m}));
    p.set_zero();
    p.H().setIdentity();
    Eigen::VectorXd x_star(n);
    for (int i = 0; i < n; ++i) x_star(i) = normal(rng);
    for (int r = 0; r < 3; ++r) {
      for (int j = 0; j < n; ++j) p.A()(r, j) = normal(rng);
    }
    p.b() = p.A() * x_star;
    Eigen::VectorXd pull = Eigen::VectorXd::Zero(n);
    for (int r = 0; r < m; ++r) {
      if (r > 0 && unit(rng) < 0.2) {
        p.C().row(r) = p.C().row(r - 1) * (1.0 + unit(rng));  // parallel / duplicate rows
      } else {
        for (int j = 0; j < n; ++j) p.C()(r, j) = normal(rng);
      }
      const double v = p.C().row(r).dot(x_star);
      if (unit(rng) < 0.15) {
        p.l()(r) = v;
        p.u()(r) = v;  // an equality written as a two-sided row
      } else {
        p.l()(r) = v;  // tight at x*
        if (unit(rng) < 0.5) p.u()(r) = v + unit(rng);
        pull += unit(rng) * p.C().row(r).transpose();
      }
    }
    // g = −H x* + Cᵀz with z ≥ 0 on tight lower sides: x* is optimal and many rows are degenerate.
    p.g() = -x_star - 0.1 * pull;
    SCOPED_TRACE(testing::Message() << "trial " << trial);
    ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
    expect_kkt(p, s);
    EXPECT_LE((s.x() - x_star).lpNorm<Eigen::Infinity>(), 1e-8);
  }
}

TEST(QpSolver, RandomGarbageInputNeverCrashesOrHangs) {
  // Random sizes, ±inf and NaN in random places, dependent rows, indefinite or zero H: every solve
  // ends with a status; an "optimal" answer must carry a valid KKT certificate.
  std::mt19937 rng(99);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_int_distribution<int> size(0, 12);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  QpProblem p({12, 12, 12});
  QpSolver s({12, 12, 12});
  int optimal = 0;
  int other = 0;
  auto garble = [&](double v) {
    const double r = unit(rng);
    if (r < 0.01) return nan;
    if (r < 0.03) return kInf;
    if (r < 0.05) return -kInf;
    if (r < 0.25) return 0.0;
    return v;
  };
  for (int trial = 0; trial < 2000; ++trial) {
    const int n = size(rng);
    ASSERT_TRUE(p.resize({n, size(rng), size(rng)}));
    p.set_zero();
    const int rank = size(rng) % (n + 1);
    Eigen::MatrixXd M(rank, n);
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < rank; ++i) M(i, j) = normal(rng);
    }
    p.H() = M.transpose() * M;
    if (unit(rng) < 0.1 && n > 0) p.H()(0, 0) -= 1.0;  // indefinite
    if (unit(rng) < 0.05 && n > 1) p.H()(1, 1) = garble(p.H()(1, 1));
    for (int i = 0; i < n; ++i) p.g()(i) = unit(rng) < 0.02 ? garble(1.0) : normal(rng);
    for (int r = 0; r < p.dims().n_eq; ++r) {
      for (int j = 0; j < n; ++j) p.A()(r, j) = unit(rng) < 0.3 ? 0.0 : normal(rng);
      p.b()(r) = unit(rng) < 0.02 ? garble(1.0) : normal(rng);
    }
    if (p.dims().n_eq > 1 && unit(rng) < 0.3) p.A().row(1) = 2.0 * p.A().row(0);
    for (int r = 0; r < p.dims().n_ineq; ++r) {
      for (int j = 0; j < n; ++j) p.C()(r, j) = unit(rng) < 0.3 ? 0.0 : normal(rng);
      const double a = garble(normal(rng) - 1.0);
      const double b = garble(normal(rng) + 1.0);
      p.l()(r) = std::isnan(a) ? a : std::min(a, b);
      p.u()(r) = std::isnan(b) ? b : std::max(a, b);
    }
    for (int j = 0; j < n; ++j) {
      p.x_lower()(j) = garble(-2.0 - unit(rng));
      p.x_upper()(j) = garble(2.0 + unit(rng));
    }
    QpSettings settings;
    settings.warm_start = unit(rng) < 0.5;
    const QpStatus st = s.solve(p, settings);
    if (st == QpStatus::kOptimal) {
      ++optimal;
      const Kkt k = kkt_of(p, s);
      const double scale = 1.0 + p.g().cwiseAbs().sum();
      EXPECT_LE(std::max({k.stationarity, k.primal, k.dual, k.complementarity}), 1e-8 * scale)
          << "trial " << trial;
    } else {
      ++other;
    }
  }
  EXPECT_GT(optimal, 100);
  EXPECT_GT(other, 100);
}

TEST(QpSolver, SolveDoesNotAllocate) {
  std::mt19937 rng(77);
  QpProblem p({60, 30, 60});
  QpProblem psd({60, 30, 60});
  QpSolver s({60, 30, 60});
  random_problem(rng, 50, 30, 50, p);
  random_problem(rng, 20, 2, 20, psd, 0.0);
  psd.H().setZero();
  psd.H().topLeftCorner(10, 10).setIdentity();
  psd.x_lower().setConstant(-3.0);
  psd.x_upper().setConstant(3.0);
  QpSettings warm;
  warm.warm_start = true;
  warm.warm_refine_first = false;
  QpSettings refine_first = warm;
  refine_first.warm_refine_first = true;
  QpSettings reuse = warm;
  reuse.hessian_unchanged = true;
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);  // not required, but the test is stricter after one
  comand::test::AllocationCounter counter;
  QpStatus a = s.solve(p, {});
  QpStatus b = s.solve(p, warm);
  QpStatus c = s.solve(p, reuse);
  QpStatus d = s.solve(psd, {});
  QpStatus e = s.solve(psd, warm);
  QpStatus g = s.solve(p, warm);
  p.g()(0) += 1e-6;  // a nearby problem: solved on the previous working set, factored directly
  QpStatus h = s.solve(p, warm);
  const bool working_set_factored = s.info().working_set_factored;
  p.H()(0, 0) *= 1.0 + 1e-9;  // H changed a little: refined on the last dual solve's factorisation
  QpStatus r = s.solve(p, refine_first);
  const bool refined_first = s.info().previous_factor_used;
  QpSettings reuse_warm = reuse;  // H unchanged: refined on the previous factorisation
  reuse_warm.warm_start = true;
  p.g()(1) += 1e-6;
  QpStatus k = s.solve(p, reuse_warm);
  const bool previous_factor = s.info().previous_factor_used;
  ASSERT_TRUE(p.resize({30, 10, 20}));
  QpStatus f = s.solve(p, warm);
  const std::size_t allocations = counter.count();
  EXPECT_EQ(allocations, 0U);
  EXPECT_EQ(g, QpStatus::kOptimal);
  EXPECT_EQ(h, QpStatus::kOptimal);
  EXPECT_EQ(k, QpStatus::kOptimal);
  EXPECT_TRUE(working_set_factored);
  EXPECT_EQ(r, QpStatus::kOptimal);
  EXPECT_TRUE(refined_first);
  EXPECT_TRUE(previous_factor);
  EXPECT_EQ(a, QpStatus::kOptimal);
  EXPECT_EQ(b, QpStatus::kOptimal);
  EXPECT_EQ(c, QpStatus::kOptimal);
  EXPECT_EQ(d, QpStatus::kOptimal);
  EXPECT_EQ(e, QpStatus::kOptimal);
  EXPECT_NE(f, QpStatus::kInvalidInput);
}

TEST(QpSolver, FirstSolveAfterConstructionDoesNotAllocate) {
  std::mt19937 rng(78);
  QpProblem p({50, 30, 50});
  random_problem(rng, 50, 30, 50, p);
  QpSolver s({50, 30, 50});
  comand::test::AllocationCounter counter;
  const QpStatus st = s.solve(p, {});
  EXPECT_EQ(counter.count(), 0U);
  EXPECT_EQ(st, QpStatus::kOptimal);
}

// Issue 17: a semidefinite problem whose proximal iterations converge only linearly (a direction
// of curvature 1e-9·max H_ii, far below ρ = 1e-6·max H_ii, contracts by ρ/(ρ + λ) ≈ 0.999 per
// proximal step). 200 proximal steps leave most of the error; the exact solve on the repeated
// working set ends it with the exact minimiser.
TEST(QpSolver, SlowProximalConvergenceEndsWithTheExactWorkingSetSolve) {
  QpProblem p({3, 0, 1});
  p.H().diagonal() << 1.0, 1e-9, 0.0;
  p.g() << -1.0, -5e-9, -1.0;  // x0 = 1, x1 = 5 (free, flat), x2 → its upper bound
  p.x_upper()(2) = 2.0;
  p.C() << 1.0, 1.0, 1.0;  // inactive at the optimum
  p.u()(0) = 100.0;
  QpSolver s({3, 0, 1});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  EXPECT_TRUE(s.info().regularized);
  EXPECT_TRUE(s.info().working_set_solved);
  EXPECT_LT(s.info().proximal_iterations, 10);
  EXPECT_NEAR(s.x()(0), 1.0, 1e-9);
  EXPECT_NEAR(s.x()(1), 5.0, 1e-6);
  EXPECT_NEAR(s.x()(2), 2.0, 1e-12);
  EXPECT_NEAR(s.info().objective, -0.5 - 12.5e-9 - 2.0, 1e-12);
  expect_kkt(p, s);
}

// Random semidefinite problems with many free variables and a spread of small curvatures: every
// solve optimal with the KKT conditions (recomputed here) of the unregularised problem.
TEST(QpSolver, SemidefiniteProblemsWithSmallCurvaturesAndFreeVariables) {
  std::mt19937 rng(17);
  std::normal_distribution<double> normal(0.0, 1.0);
  QpProblem p({40, 4, 20});
  QpSolver s({40, 4, 20});
  for (int trial = 0; trial < 6; ++trial) {
    const int n = 20 + 4 * trial;
    random_problem(rng, n, 4, 20, p, 0.0);
    Eigen::MatrixXd Q = Eigen::MatrixXd::Identity(n, n);
    Eigen::MatrixXd G(n, n);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) G(i, j) = normal(rng);
    Q = Eigen::HouseholderQR<Eigen::MatrixXd>(G).householderQ();
    Eigen::VectorXd eig(n);
    for (int i = 0; i < n; ++i) eig(i) = i < n / 2 ? 1.0 + i : (i < 3 * n / 4 ? std::pow(10.0, -7.0 - (i % 3)) : 0.0);
    p.H() = Q * eig.asDiagonal() * Q.transpose();
    p.H() = 0.5 * (p.H() + p.H().transpose()).eval();
    p.x_lower().setConstant(-3.0);  // bounded, most bounds inactive
    p.x_upper().setConstant(3.0);
    SCOPED_TRACE(testing::Message() << "n=" << n);
    ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
    EXPECT_TRUE(s.info().regularized);
    expect_kkt(p, s);
  }
}

// Issue 17: a semidefinite H whose rounding leaves an eigenvalue of −1.3e-5 (relative to
// max H_ii = 2) is solved as semidefinite; a clearly negative eigenvalue is still non-convex, and
// with the tolerance set to 0 the tiny one is too.
TEST(QpSolver, TinyNegativeEigenvaluesAreToleratedAsNamedInTheSettings) {
  std::mt19937 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  const int n = 6;
  Eigen::MatrixXd G(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) G(i, j) = normal(rng);
  const Eigen::MatrixXd Q = Eigen::HouseholderQR<Eigen::MatrixXd>(G).householderQ();
  Eigen::VectorXd eig(n);
  eig << 2.0, 1.5, 1.0, 0.5, 0.0, -1.3e-5;
  QpProblem p({n, 1, 0});
  p.H() = Q * eig.asDiagonal() * Q.transpose();
  p.H() = 0.5 * (p.H() + p.H().transpose()).eval();
  for (int i = 0; i < n; ++i) p.g()(i) = normal(rng);
  p.A().setOnes();
  p.b()(0) = 1.0;
  p.x_lower().setConstant(-1.0);
  p.x_upper().setConstant(1.0);
  QpSolver s({n, 1, 0});
  QpSettings settings;
  ASSERT_GE(settings.negative_eigenvalue_tol, 1.3e-5 / 2.0);
  ASSERT_EQ(s.solve(p, settings), QpStatus::kOptimal);
  EXPECT_TRUE(s.info().regularized);
  expect_kkt(p, s);
  QpSettings strict;
  strict.negative_eigenvalue_tol = 0.0;
  EXPECT_EQ(s.solve(p, strict), QpStatus::kNonConvex);
  EXPECT_TRUE(std::isnan(s.info().objective));
  eig(n - 1) = -1e-2;
  p.H() = Q * eig.asDiagonal() * Q.transpose();
  p.H() = 0.5 * (p.H() + p.H().transpose()).eval();
  EXPECT_EQ(s.solve(p, settings), QpStatus::kNonConvex);
}

// max_iterations bounds every solve (definite, warm, semidefinite); a capped solve is never
// reported as optimal and carries no objective.
TEST(QpSolver, IterationCapBoundsEverySolveAndReportsNoObjective) {
  std::mt19937 rng(8);
  QpProblem p({30, 5, 40});
  random_problem(rng, 30, 5, 40, p);
  QpSolver s({30, 5, 40});
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  const int full = s.info().iterations;
  ASSERT_GT(full, 3);
  QpSettings capped;
  capped.max_iterations = full - 1;
  EXPECT_EQ(s.solve(p, capped), QpStatus::kIterationLimit);
  EXPECT_LE(s.info().iterations, full - 1);
  EXPECT_TRUE(std::isnan(s.info().objective));
  capped.max_iterations = full;
  EXPECT_EQ(s.solve(p, capped), QpStatus::kOptimal);  // the cap is inclusive
  // Semidefinite: the cap counts the main-loop iterations of all proximal runs together.
  random_problem(rng, 30, 5, 40, p, 0.0);
  p.H().bottomRightCorner(10, 10).setZero();
  p.H().topRightCorner(20, 10).setZero();
  p.H().bottomLeftCorner(10, 20).setZero();
  p.x_lower().setConstant(-5.0);
  p.x_upper().setConstant(5.0);
  ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
  ASSERT_TRUE(s.info().regularized);
  capped.max_iterations = 2;
  EXPECT_EQ(s.solve(p, capped), QpStatus::kIterationLimit);
  EXPECT_LE(s.info().iterations, 2);
  EXPECT_TRUE(std::isnan(s.info().objective));
}

// Sparse semidefinite problem like the Maros–Meszaros ones the issue measured: a rank-deficient
// least-squares H (rank n/2), free variables, a few equalities and two-sided rows of 4–5
// nonzeros each, the linear term in the range of H (bounded below).
void sparse_semidefinite_problem(std::mt19937& rng, int n, QpProblem& p) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::uniform_int_distribution<int> col(0, n - 1);
  const int n_eq = n / 8;
  const int n_ineq = n / 2;
  ASSERT_TRUE(p.resize({n, n_eq, n_ineq}));
  p.set_zero();
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(n / 2, n);
  for (int r = 0; r < n / 2; ++r) {
    for (int t = 0; t < 4; ++t) D(r, col(rng)) = unit(rng);
  }
  p.H() = D.transpose() * D;
  Eigen::VectorXd c(n / 2);
  for (int r = 0; r < n / 2; ++r) c(r) = unit(rng);
  p.g() = D.transpose() * c;
  Eigen::VectorXd x0(n);
  for (int j = 0; j < n; ++j) x0(j) = unit(rng);
  for (int r = 0; r < n_eq; ++r) {
    for (int t = 0; t < 5; ++t) p.A()(r, col(rng)) = unit(rng);
  }
  p.b() = p.A() * x0;
  for (int r = 0; r < n_ineq; ++r) {
    for (int t = 0; t < 5; ++t) p.C()(r, col(rng)) = unit(rng);
    const double v = p.C().row(r).dot(x0);
    p.l()(r) = v - 0.15 * (1.0 + unit(rng));
    p.u()(r) = v + 0.15 * (1.0 + unit(rng));
  }
  for (int j = 0; j < n; j += 3) {
    p.x_lower()(j) = x0(j) - 1.0;
    p.x_upper()(j) = x0(j) + 1.0;
  }
}

// Issue 17: each proximal step after the first resumes the dual method on the factorisation and
// working set of the step before (no working set re-added: warm_start_adds stays 0), with the
// same result as re-adding it (proximal_resume off) and the KKT conditions of the unregularised
// problem.
TEST(QpSolver, ProximalStepsResumeOnThePreviousStepsFactorisation) {
  std::mt19937 rng(1717);
  QpProblem p({100, 12, 50});
  QpSolver resumed({100, 12, 50});
  QpSolver readded({100, 12, 50});
  QpSettings off;
  off.proximal_resume = false;
  int checked = 0;
  for (int trial = 0; trial < 4; ++trial) {
    const int n = 40 + 20 * trial;
    sparse_semidefinite_problem(rng, n, p);
    SCOPED_TRACE(testing::Message() << "n=" << n);
    ASSERT_EQ(resumed.solve(p, {}), QpStatus::kOptimal);
    ASSERT_EQ(readded.solve(p, off), QpStatus::kOptimal);
    EXPECT_TRUE(resumed.info().regularized);
    ASSERT_GE(resumed.info().proximal_iterations, 2);
    EXPECT_EQ(resumed.info().warm_start_adds, 0);
    // Without resuming, every step after the first re-adds the active inequalities.
    EXPECT_GT(readded.info().warm_start_adds, 0);
    EXPECT_EQ(resumed.info().proximal_iterations, readded.info().proximal_iterations);
    const double obj = readded.info().objective;
    EXPECT_NEAR(resumed.info().objective, obj, 1e-10 * (1.0 + std::abs(obj)));
    EXPECT_LT((resumed.x() - readded.x()).lpNorm<Eigen::Infinity>(),
              1e-8 * (1.0 + readded.x().lpNorm<Eigen::Infinity>()));
    expect_kkt(p, resumed);
    ++checked;
  }
  EXPECT_EQ(checked, 4);
}

// Sparse data (n ≥ 64, few nonzeros) take the sparse paths: the product Jᵀa for a sparse row, C x
// over compressed rows, the right-looking Cholesky factorisation of a sparse H (zero multipliers
// skipped) and J0 = U⁻¹ over U's profile; the same problem with every zero of H, A and C replaced
// by 1e-300 (so nothing is sparse) takes the dense paths and gives the same solution, with the
// same semidefinite/definite classification.
TEST(QpSolver, SparseRowProductAgreesWithTheDenseProduct) {
  std::mt19937 rng(64);
  QpProblem sparse({120, 15, 60});
  QpProblem dense({120, 15, 60});
  QpSolver a({120, 15, 60});
  QpSolver b({120, 15, 60});
  for (int n : {64, 120}) {
    sparse_semidefinite_problem(rng, n, sparse);
    // A definite variant too (the dual method without proximal steps).
    for (int variant = 0; variant < 2; ++variant) {
      if (variant == 1) sparse.H().diagonal().array() += 0.5;
      copy_with_full_envelope(sparse, dense, /*fill_constraints=*/true);
      SCOPED_TRACE(testing::Message() << "n=" << n << " variant=" << variant);
      expect_same_solution(sparse, dense, a, b, /*regularized=*/variant == 0);
    }
  }
}

// Issue 17, seventh session: for n < 64 the Cholesky factorisation is left-looking over H's
// envelope (column j from the finished columns that reach row j). A banded block, an uncoupled
// diagonal block (the whole-body QP's slack variables) and one long coupling that widens the
// envelope, definite and rank-deficient: the same solution and classification as the same
// problem with every zero of H replaced by 1e-300 (full envelope: every column from all earlier
// ones).
TEST(QpSolver, LeftLookingCholeskyFollowsTheEnvelope) {
  std::mt19937 rng(4711);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const int n = 48;
  const int band_n = 30;
  QpProblem sparse({n, 6, 8});
  QpProblem dense({n, 6, 8});
  QpSolver a({n, 6, 8});
  QpSolver b({n, 6, 8});
  for (int variant = 0; variant < 2; ++variant) {
    sparse.set_zero();
    // Banded block H₁ = DᵀD, D banded (bandwidth 2); one row fewer than columns when variant 1
    // (rank-deficient: semidefinite H).
    const int rows = variant == 0 ? band_n : band_n - 1;
    Eigen::MatrixXd D = Eigen::MatrixXd::Zero(rows, band_n);
    for (int r = 0; r < rows; ++r) {
      for (int c = r; c < std::min(band_n, r + 3); ++c) {
        D(r, c) = c == r ? 2.0 + unit(rng) : unit(rng);
      }
    }
    sparse.H().topLeftCorner(band_n, band_n) = D.transpose() * D;
    for (int j = band_n; j < n; ++j) sparse.H()(j, j) = 1.0 + 0.5 * unit(rng);
    // A coupling from column 3 to row 40: the envelope of columns 3…40 reaches row 40.
    sparse.H()(40, 3) = sparse.H()(3, 40) = 0.05;
    for (int j = 0; j < n; ++j) sparse.g()(j) = unit(rng);
    for (int r = 0; r < 6; ++r) {
      for (int j = 0; j < n; ++j) sparse.A()(r, j) = unit(rng);
      sparse.b()(r) = unit(rng);
    }
    for (int r = 0; r < 8; ++r) {
      for (int j = 0; j < n; ++j) sparse.C()(r, j) = unit(rng);
      sparse.l()(r) = -0.5;
      sparse.u()(r) = 0.5;
    }
    copy_with_full_envelope(sparse, dense, /*fill_constraints=*/false);
    SCOPED_TRACE(testing::Message() << "variant=" << variant);
    expect_same_solution(sparse, dense, a, b, /*regularized=*/variant == 1);
    // Something beyond the equality solution is active in at least one variant's definite solve.
    if (variant == 0) {
      EXPECT_GT(a.info().active_count, 6);
    }
  }
}

// Generalised HS28 (Maros–Meszaros GENHS28 at n = 10, here also n = 100): min Σ(x_i + x_{i+1})²
// s.t. x_i + 2x_{i+1} + 3x_{i+2} = 1, all variables free, H of rank n − 1. The optimum of an
// equality-constrained QP solves its KKT system, computed here independently by a pivoted LU.
TEST(QpSolver, GeneralisedHs28MatchesItsKktSystem) {
  for (int n : {10, 100}) {
    const int m = n - 2;
    QpProblem p({n, m, 0});
    p.set_zero();
    for (int i = 0; i + 1 < n; ++i) {
      p.H()(i, i) += 2.0;
      p.H()(i + 1, i + 1) += 2.0;
      p.H()(i, i + 1) += 2.0;
      p.H()(i + 1, i) += 2.0;
    }
    for (int i = 0; i < m; ++i) {
      p.A()(i, i) = 1.0;
      p.A()(i, i + 1) = 2.0;
      p.A()(i, i + 2) = 3.0;
      p.b()(i) = 1.0;
    }
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n + m, n + m);
    K.topLeftCorner(n, n) = p.H();
    K.topRightCorner(n, m) = p.A().transpose();
    K.bottomLeftCorner(m, n) = p.A();
    Eigen::VectorXd rhs(n + m);
    rhs.head(n) = -p.g();
    rhs.tail(m) = p.b();
    const Eigen::VectorXd sol = K.fullPivLu().solve(rhs);
    const Eigen::VectorXd x = sol.head(n);
    const double expected = 0.5 * x.dot(p.H() * x);
    QpSolver s({n, m, 0});
    SCOPED_TRACE(testing::Message() << "n=" << n);
    ASSERT_EQ(s.solve(p, {}), QpStatus::kOptimal);
    EXPECT_TRUE(s.info().regularized);
    EXPECT_NEAR(s.info().objective, expected, 1e-10 * expected);
    EXPECT_LT((s.x() - x).lpNorm<Eigen::Infinity>(), 1e-8);
    expect_kkt(p, s);
  }
}

// Whole-body-QP-like structure for singleton elimination: nk coupled variables (dense H, some
// bounded), per "contact" six equality rows J x_K + s = b with a slack s of diagonal cost, three
// rows Σ x_f − σ = b with a slack σ, one row over x_K only; inequality rows on x_K only.
void slack_problem(std::mt19937& rng, int nk, int contacts, int n_ineq, QpProblem& p) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const int ns = 6 * contacts + 3;
  const int n = nk + ns;
  const int n_eq = ns + 1;
  ASSERT_TRUE(p.resize({n, n_eq, n_ineq}));
  p.set_zero();
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(nk, nk);
  for (int j = 0; j < nk; ++j) {
    for (int i = 0; i < nk; ++i) M(i, j) = normal(rng);
  }
  p.H().topLeftCorner(nk, nk) = M.transpose() * M / nk + 0.1 * Eigen::MatrixXd::Identity(nk, nk);
  for (int k = nk; k < n; ++k) p.H()(k, k) = std::pow(10.0, 4.0 * unit(rng) - 1.0);
  Eigen::VectorXd x_feas(n);
  for (int i = 0; i < n; ++i) {
    p.g()(i) = 3.0 * normal(rng);
    x_feas(i) = normal(rng);
  }
  int row = 0;
  for (int c = 0; c < contacts; ++c) {
    for (int r = 0; r < 6; ++r, ++row) {
      for (int j = 0; j < nk / 2; ++j) p.A()(row, j) = normal(rng);
      p.A()(row, nk + row) = 1.0;
    }
  }
  for (int r = 0; r < 3; ++r, ++row) {
    p.A()(row, nk / 2 + r) = 1.0;
    p.A()(row, nk - 1 - r) = 1.0;
    p.A()(row, nk + row) = -1.0;
  }
  for (int j = 0; j < nk; ++j) p.A()(row, j) = normal(rng);
  p.b() = p.A() * x_feas;
  for (int r = 0; r < n_ineq; ++r) {
    for (int j = 0; j < nk; ++j) p.C()(r, j) = normal(rng);
    const double v = p.C().row(r).dot(x_feas);
    if (unit(rng) < 0.5) {
      p.l()(r) = v - 0.5 * unit(rng);
      p.u()(r) = v + 0.5 * unit(rng);
    } else {
      p.l()(r) = v - unit(rng);
    }
  }
  for (int j = 0; j < nk; ++j) {
    if (unit(rng) < 0.3) {
      p.x_lower()(j) = x_feas(j) - 0.3 * unit(rng);
      p.x_upper()(j) = x_feas(j) + 0.3 * unit(rng);
    }
  }
}

// a solved with elimination, b without: same x, multipliers, objective; a's KKT on p.
void expect_same_as_without_elimination(const QpProblem& p, const QpSolver& a, const QpSolver& b) {
  const double obj = b.info().objective;
  EXPECT_NEAR(a.info().objective, obj, 1e-10 * (1.0 + std::abs(obj)));
  EXPECT_LT((a.x() - b.x()).lpNorm<Eigen::Infinity>(), 1e-9 * (1.0 + b.x().lpNorm<Eigen::Infinity>()));
  const double y_scale = 1.0 + b.y().lpNorm<Eigen::Infinity>() + b.z().lpNorm<Eigen::Infinity>();
  EXPECT_LT((a.y() - b.y()).lpNorm<Eigen::Infinity>(), 1e-8 * y_scale);
  if (p.dims().n_ineq > 0) {
    EXPECT_LT((a.z() - b.z()).lpNorm<Eigen::Infinity>(), 1e-8 * y_scale);
  }
  EXPECT_LT((a.w() - b.w()).lpNorm<Eigen::Infinity>(), 1e-8 * y_scale);
  EXPECT_EQ(a.info().active_count, b.info().active_count);
  expect_kkt(p, a);
}

TEST(QpSolver, SingletonEliminationMatchesTheFullSolve) {
  std::mt19937 rng(2026);
  QpProblem p({60, 30, 40});
  QpSolver with({60, 30, 40});
  QpSolver without({60, 30, 40});
  QpSettings on;
  on.presolve_singletons = true;
  QpSettings off;
  int with_main_loop = 0;
  for (int trial = 0; trial < 24; ++trial) {
    const int contacts = 1 + trial % 2;
    const int nk = 12 + trial;
    slack_problem(rng, nk, contacts, trial % 3 == 0 ? 0 : 10 + trial, p);
    const int ns = 6 * contacts + 3;
    ASSERT_EQ(with.solve(p, on), QpStatus::kOptimal) << trial;
    ASSERT_EQ(without.solve(p, off), QpStatus::kOptimal) << trial;
    EXPECT_EQ(with.info().eliminated, ns) << trial;
    EXPECT_EQ(without.info().eliminated, 0) << trial;
    with_main_loop += with.info().iterations > 0;
    expect_same_as_without_elimination(p, with, without);
  }
  EXPECT_GE(with_main_loop, 6);  // inequalities active in a good part of them

  // Not eliminable: a bound, an inequality entry, an off-diagonal cost entry, a second nonzero in
  // another equality row, a coefficient below 1e-3 of its row; two slacks in one row: one goes.
  slack_problem(rng, 20, 2, 15, p);
  const int nk = 20;
  p.x_lower()(nk + 0) = -10.0;
  p.C()(3, nk + 1) = 0.5;
  p.H()(nk + 2, 4) = p.H()(4, nk + 2) = 0.01;
  p.A()(7, nk + 3) = 0.2;
  p.A()(4, nk + 4) = 1e-4;
  p.A()(6, nk + 6) = 0.0;
  p.A()(5, nk + 6) = 2.0;  // row 5 has the singletons 5 and 6: 6 (larger coefficient) goes
  ASSERT_EQ(with.solve(p, on), QpStatus::kOptimal);
  ASSERT_EQ(without.solve(p, off), QpStatus::kOptimal);
  EXPECT_EQ(with.info().eliminated, 15 - 6);  // slacks 0, 1, 2, 3, 4 and 5 stay
  expect_same_as_without_elimination(p, with, without);
}

// The walking QP's case (docs/performance.md, ninth session): slack weight 1e5 on variables of
// ≈ 200, folded into the reduced H as 1e5·ccᵀ. The refinement in the original variables brings
// the original problem's stationarity and equality residuals to the full solve's level or below.
TEST(QpSolver, SingletonEliminationWithAHeavySlackWeightIsAsAccurateAsTheFullSolve) {
  std::mt19937 rng(17);
  QpProblem p({60, 30, 40});
  QpSolver with({60, 30, 40});
  QpSolver without({60, 30, 40});
  QpSettings on;
  on.presolve_singletons = true;
  int with_main_loop = 0;
  for (int trial = 0; trial < 16; ++trial) {
    const int contacts = 1 + trial % 2;
    const int nk = 18 + trial;
    slack_problem(rng, nk, contacts, trial % 4 == 0 ? 0 : 12 + trial, p);
    const int n = p.dims().n;
    for (int k = nk; k < n; ++k) p.H()(k, k) = 1e5;
    constexpr double kScale = 200.0;  // the solution scales with g, b and the bounds
    p.g() *= kScale;
    p.b() *= kScale;
    p.l() *= kScale;
    p.u() *= kScale;
    p.x_lower() *= kScale;
    p.x_upper() *= kScale;
    ASSERT_EQ(with.solve(p, on), QpStatus::kOptimal) << trial;
    ASSERT_EQ(without.solve(p, {}), QpStatus::kOptimal) << trial;
    EXPECT_EQ(with.info().eliminated, 6 * contacts + 3) << trial;
    with_main_loop += with.info().iterations > 0;
    // Stationarity and the equality rows, where the folded weight shows (without the refinement:
    // stationarity 5e-6…1e-4 on these, 3–400 times the full solve's).
    EXPECT_LE(with.info().kkt.stationarity, 2.0 * without.info().kkt.stationarity + 1e-11) << trial;
    EXPECT_LE(with.info().kkt.primal_eq, 2.0 * without.info().kkt.primal_eq + 1e-12) << trial;
    const double obj = without.info().objective;
    EXPECT_NEAR(with.info().objective, obj, 1e-12 * (1.0 + std::abs(obj))) << trial;
    EXPECT_LT((with.x() - without.x()).lpNorm<Eigen::Infinity>(),
              1e-10 * (1.0 + without.x().lpNorm<Eigen::Infinity>()))
        << trial;
  }
  EXPECT_GE(with_main_loop, 4);
}

TEST(QpSolver, SingletonEliminationWarmStartedOnNearbyProblemsMatchesCold) {
  std::mt19937 rng(7);
  QpProblem p({50, 30, 40});
  QpSolver warm_solver({50, 30, 40});
  QpSolver cold_solver({50, 30, 40});
  QpSettings warm;
  warm.warm_start = true;
  warm.presolve_singletons = true;
  QpSettings cold;
  slack_problem(rng, 24, 2, 20, p);
  std::normal_distribution<double> normal(0.0, 1.0);
  int on_working_set = 0;
  int with_main_loop = 0;
  for (int cycle = 0; cycle < 30; ++cycle) {
    // Every entry of H (kept block), g, A and b changes a little; from cycle 20 on a larger change
    // of g moves the active set; cycle 25 switches to one contact (other sizes) and back at 27.
    const double eps = cycle < 20 ? 1e-5 : 0.3;
    if (cycle == 25) slack_problem(rng, 24, 1, 20, p);
    if (cycle == 27) slack_problem(rng, 24, 2, 20, p);
    const int nk = 24;
    for (int i = 0; i < nk; ++i) {
      for (int j = 0; j <= i; ++j) {
        const double d = 1e-5 * normal(rng) * std::abs(p.H()(i, j));
        p.H()(i, j) += d;
        if (i != j) p.H()(j, i) = p.H()(i, j);
      }
    }
    for (int i = 0; i < p.dims().n; ++i) p.g()(i) += eps * normal(rng);
    for (int r = 0; r < p.dims().n_eq; ++r) {
      for (int j = 0; j < nk; ++j) {
        if (p.A()(r, j) != 0.0) p.A()(r, j) *= 1.0 + 1e-5 * normal(rng);
      }
      p.b()(r) += 1e-5 * normal(rng);
    }
    ASSERT_EQ(warm_solver.solve(p, warm), QpStatus::kOptimal) << cycle;
    ASSERT_EQ(cold_solver.solve(p, cold), QpStatus::kOptimal) << cycle;
    EXPECT_GT(warm_solver.info().eliminated, 0) << cycle;
    on_working_set += warm_solver.info().working_set_factored || warm_solver.info().previous_factor_used;
    with_main_loop += warm_solver.info().iterations > 0;
    expect_same_as_without_elimination(p, warm_solver, cold_solver);
  }
  EXPECT_GE(on_working_set, 15);  // the reduced solver's own warm start on its working set
  EXPECT_GE(with_main_loop, 1);
  // A caller-given warm-start set (in the original indices) is used by the full solve.
  const std::vector<ActiveConstraint> set(warm_solver.active_set().begin(), warm_solver.active_set().end());
  ASSERT_TRUE(warm_solver.set_warm_start(set));
  ASSERT_EQ(warm_solver.solve(p, warm), QpStatus::kOptimal);
  EXPECT_EQ(warm_solver.info().eliminated, 0);
  EXPECT_EQ(warm_solver.info().warm_start_adds, static_cast<int>(set.size()));
  EXPECT_EQ(warm_solver.info().iterations, 0);  // the mapped set is the optimal one
  expect_same_as_without_elimination(p, warm_solver, cold_solver);
}

TEST(QpSolver, SingletonEliminationIsNotUsedWithAnUnchangedHessianAndFallsBackWhenNotOptimal) {
  std::mt19937 rng(11);
  QpProblem p({40, 20, 30});
  QpSolver s({40, 20, 30});
  QpSolver ref({40, 20, 30});
  QpSettings on;
  on.presolve_singletons = true;
  QpSettings off;
  slack_problem(rng, 16, 1, 12, p);
  QpSettings reuse = on;
  reuse.hessian_unchanged = true;
  ASSERT_EQ(s.solve(p, reuse), QpStatus::kOptimal);
  EXPECT_EQ(s.info().eliminated, 0);
  ASSERT_EQ(s.solve(p, on), QpStatus::kOptimal);
  EXPECT_EQ(s.info().eliminated, 9);
  // After a reduced solve, hessian_unchanged must not reuse an older factorisation of the outer
  // solver: H changed between the solves, the result is still this problem's.
  p.H().topLeftCorner(16, 16) *= 2.0;
  ASSERT_EQ(s.solve(p, reuse), QpStatus::kOptimal);
  EXPECT_FALSE(s.info().factorization_reused);
  ASSERT_EQ(ref.solve(p, off), QpStatus::kOptimal);
  expect_same_as_without_elimination(p, s, ref);
  // Infeasible: two contradicting inequality rows on the kept variables; same status as the full
  // solve (the reduced solve is not optimal, so the full one decides).
  p.C().row(1) = p.C().row(0);
  p.l()(0) = 1.0, p.u()(0) = 2.0;
  p.l()(1) = 3.0, p.u()(1) = 4.0;
  EXPECT_EQ(s.solve(p, on), QpStatus::kInfeasible);
  EXPECT_EQ(ref.solve(p, off), QpStatus::kInfeasible);
  EXPECT_TRUE(std::isnan(s.info().objective));
}

TEST(QpSolver, SingletonEliminationDoesNotAllocate) {
  std::mt19937 rng(5);
  QpProblem p({50, 30, 40});
  QpProblem p1({50, 30, 40});
  QpSolver s({50, 30, 40});
  slack_problem(rng, 24, 2, 20, p);
  slack_problem(rng, 24, 1, 20, p1);
  QpSettings on;
  on.presolve_singletons = true;
  QpSettings warm = on;
  warm.warm_start = true;
  ASSERT_EQ(s.solve(p, on), QpStatus::kOptimal);
  comand::test::AllocationCounter counter;
  const QpStatus a = s.solve(p, on);
  const int eliminated_cold = s.info().eliminated;
  p.g()(0) += 1e-6;
  const QpStatus b = s.solve(p, warm);
  const int eliminated_warm = s.info().eliminated;
  const bool on_working_set = s.info().working_set_factored || s.info().previous_factor_used;
  const QpStatus c = s.solve(p1, warm);  // other sizes and pattern
  const std::size_t allocations = counter.count();
  EXPECT_EQ(allocations, 0U);
  EXPECT_EQ(a, QpStatus::kOptimal);
  EXPECT_EQ(b, QpStatus::kOptimal);
  EXPECT_EQ(c, QpStatus::kOptimal);
  EXPECT_EQ(eliminated_cold, 15);
  EXPECT_EQ(eliminated_warm, 15);
  EXPECT_TRUE(on_working_set);
  EXPECT_EQ(s.info().eliminated, 9);
}

}  // namespace
}  // namespace comand::control::qp
