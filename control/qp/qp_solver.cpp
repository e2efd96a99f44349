#include "control/qp/qp_solver.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace comand::control::qp {

namespace {

// A finite sum proves every entry finite (one vectorised pass); otherwise check entry by entry
// (the sum may only have overflowed).
[[nodiscard]] bool all_finite(const auto& m) noexcept {
  if (m.size() == 0 || std::isfinite(m.sum())) return true;
  return m.allFinite();
}

[[nodiscard]] bool any_nan(const auto& v) noexcept {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (std::isnan(v(i))) return true;
  }
  return false;
}

// Rotates columns (a, b) of J by the Givens rotation (c, s): a' = c a + s b, b' = −s a + c b.
void rotate_columns(Eigen::MatrixXd& J, int n, int a, int b, double c, double s) noexcept {
  double* ca = J.col(a).data();
  double* cb = J.col(b).data();
  for (int i = 0; i < n; ++i) {
    const double va = ca[i];
    const double vb = cb[i];
    ca[i] = c * va + s * vb;
    cb[i] = -s * va + c * vb;
  }
}

// J ← J − w vᵀ for the n × m column-major block J (leading dimension ld): four columns per pass
// over w (one load of w per four column updates), contiguous and vectorisable.
void rank_one_update(double* J, Eigen::Index ld, int n, int m, const double* w,
                     const double* v) noexcept {
  int j = 0;
  for (; j + 4 <= m; j += 4) {
    double* c0 = J + j * ld;
    double* c1 = c0 + ld;
    double* c2 = c1 + ld;
    double* c3 = c2 + ld;
    const double v0 = v[j];
    const double v1 = v[j + 1];
    const double v2 = v[j + 2];
    const double v3 = v[j + 3];
    for (int i = 0; i < n; ++i) {
      const double wi = w[i];
      c0[i] -= wi * v0;
      c1[i] -= wi * v1;
      c2[i] -= wi * v2;
      c3[i] -= wi * v3;
    }
  }
  for (; j < m; ++j) {
    double* c = J + j * ld;
    const double vj = v[j];
    for (int i = 0; i < n; ++i) c[i] -= w[i] * vj;
  }
}

// Σ a_i b_i over len entries (Eigen's vectorised reduction; a plain loop is not vectorised
// without reassociation).
[[nodiscard]] double dot_n(const double* a, const double* b, int len) noexcept {
  if (len <= 0) return 0.0;
  return Eigen::Map<const Eigen::VectorXd>(a, len).dot(Eigen::Map<const Eigen::VectorXd>(b, len));
}

// Rows with at most n / kSparseRowDensity nonzeros take the sparse product Jᵀa when
// n ≥ kSparseRowMinN (below that the dense product is as fast and the scan would only add).
constexpr int kSparseRowMinN = 64;
constexpr int kSparseRowDensity = 4;

// Relative KKT residual on the working set at which the warm refinement counts as converged.
constexpr double kRefinementTol = 1e-13;

#ifdef EIGEN_RUNTIME_NO_MALLOC
// With COMAND_EIGEN_NO_MALLOC, Eigen asserts if anything inside solve() allocates.
class NoMallocScope {
 public:
  NoMallocScope() noexcept : previous_(Eigen::internal::is_malloc_allowed()) {
    Eigen::internal::set_is_malloc_allowed(false);
  }
  ~NoMallocScope() { Eigen::internal::set_is_malloc_allowed(previous_); }
  NoMallocScope(const NoMallocScope&) = delete;
  NoMallocScope& operator=(const NoMallocScope&) = delete;

 private:
  bool previous_;
};
#endif

}  // namespace

const char* to_string(QpStatus status) noexcept {
  switch (status) {
    case QpStatus::kOptimal: return "optimal";
    case QpStatus::kInfeasible: return "infeasible";
    case QpStatus::kIterationLimit: return "iteration_limit";
    case QpStatus::kNumericalFailure: return "numerical_failure";
    case QpStatus::kNonConvex: return "non_convex";
    case QpStatus::kInvalidInput: return "invalid_input";
  }
  return "unknown";
}

double KktResiduals::max() const noexcept {
  return std::max({stationarity, primal_eq, primal_ineq, dual, complementarity});
}

QpSolver::QpSolver(QpDimensions max) : QpSolver(max, false) {}

QpSolver::QpSolver(QpDimensions max, bool inner) : max_(max), dims_{}, inner_mode_(inner) {
  if (max.n < 0 || max.n_eq < 0 || max.n_ineq < 0) {
    throw std::invalid_argument("QpSolver: maximum dimensions must be non-negative, got n=" +
                                std::to_string(max.n) + " n_eq=" + std::to_string(max.n_eq) +
                                " n_ineq=" + std::to_string(max.n_ineq));
  }
  const int n = max.n;
  const int m = std::max({n, max.n_eq, max.n_ineq});
  U_.setZero(n, n);
  J0_.setZero(n, n);
  J_.setZero(n, n);
  R_.setZero(n, n);
  B_.setZero(n, n);
  Nt_.setZero(n, n);
  x_.setZero(n);
  y_.setZero(max.n_eq);
  z_.setZero(max.n_ineq);
  w_.setZero(n);
  d_.setZero(n);
  zdir_.setZero(n);
  r_.setZero(n);
  u_.setZero(n + 1);
  work_.setZero(m);
  g_eff_.setZero(n);
  x_prev_.setZero(n);
  cx_.setZero(m);
  row_norm_.setZero(max.n_ineq);
  rhs_cache_.setZero(n);
  res_s_.setZero(n);
  res_p_.setZero(n);
  dx_.setZero(n);
  du_.setZero(n);
  jg_.setZero(n);
  v_.setZero(n);
  nz_value_.setZero(n);
  nz_index_.assign(static_cast<std::size_t>(n), 0);
  l_bottom_.assign(static_cast<std::size_t>(n), 0);
  if (n >= kSparseRowMinN && max.n_ineq > 0) {
    const auto cap = static_cast<std::size_t>(max.n_ineq) * static_cast<std::size_t>(n / kSparseRowDensity);
    c_ptr_.assign(static_cast<std::size_t>(max.n_ineq) + 1, 0);
    c_col_.assign(cap, 0);
    c_val_.assign(cap, 0.0);
  }
  active_.resize(static_cast<std::size_t>(n));
  final_active_.resize(static_cast<std::size_t>(n));
  prox_active_.resize(static_cast<std::size_t>(n));
  ineq_state_.assign(static_cast<std::size_t>(max.n_ineq), 0);
  bound_state_.assign(static_cast<std::size_t>(n), 0);
  eq_redundant_.assign(static_cast<std::size_t>(max.n_eq), 0);
  if (!inner && max.n_eq > 0) {
    inner_ = std::unique_ptr<QpSolver>(new QpSolver(max, true));
    reduced_ = std::make_unique<QpProblem>(max);
    elim_row_.assign(static_cast<std::size_t>(n), -1);
    last_elim_row_.assign(static_cast<std::size_t>(n), -1);
    kept_.assign(static_cast<std::size_t>(n), 0);
    col_count_.assign(static_cast<std::size_t>(n), 0);
    row_var_.assign(static_cast<std::size_t>(max.n_eq), -1);
  }
}

bool QpSolver::set_warm_start(std::span<const ActiveConstraint> set) noexcept {
  if (set.size() > final_active_.size()) return false;
  std::copy(set.begin(), set.end(), final_active_.begin());
  final_count_ = static_cast<int>(set.size());
  ref_valid_ = false;  // the factorisation is not the one of this set
  warm_from_inner_ = false;
  return true;
}

QpStatus QpSolver::check_input(const QpProblem& p) const noexcept {
  const QpDimensions& d = p.dims();
  if (d.n > max_.n || d.n_eq > max_.n_eq || d.n_ineq > max_.n_ineq) return QpStatus::kInvalidInput;
  if (!all_finite(p.H()) || !all_finite(p.g()) || !all_finite(p.A()) || !all_finite(p.b()) ||
      !all_finite(p.C())) {
    return QpStatus::kInvalidInput;
  }
  if (any_nan(p.l()) || any_nan(p.u()) || any_nan(p.x_lower()) || any_nan(p.x_upper())) {
    return QpStatus::kInvalidInput;
  }
  // H must be symmetric (both triangles are used).
  const auto H = p.H();
  double scale = 1.0;
  for (int i = 0; i < d.n; ++i) scale = std::max(scale, std::abs(H(i, i)));
  for (int j = 0; j < d.n; ++j) {
    // Column j below the diagonal against row j right of it.
    const int len = d.n - j - 1;
    if (len > 0 && ((H.col(j).tail(len) - H.row(j).tail(len).transpose()).cwiseAbs().maxCoeff() >
                    1e-9 * scale)) {
      return QpStatus::kInvalidInput;
    }
  }
  return QpStatus::kOptimal;
}

QpSolver::Factor QpSolver::cholesky(const QpProblem& p, double shift) noexcept {
  const int n = dims_.n;
  const auto H = p.H();
  const Factor fail = shift > 0.0 ? Factor::kIndefinite : Factor::kSingular;
  if (n >= kSparseRowMinN) {
    // A sparse H (at most a quarter of the strict lower triangle nonzero, e.g. the banded or
    // diagonal Hessians of test sets such as Maros–Meszaros) takes the right-looking
    // factorisation of definite(), whose zero multipliers skip their column updates (a banded H
    // costs O(n·band²) instead of n³/6); the result is transposed into U_.
    long nnz = 0;
    for (int j = 0; j < n; ++j) {
      const double* h = H.col(j).data();
      for (int i = j + 1; i < n; ++i) nnz += h[i] != 0.0 ? 1 : 0;
    }
    if (4 * nnz <= static_cast<long>(n) * (n - 1) / 2) {
      if (!lower_cholesky(p, shift)) return fail;
      factor_to_upper();
      return Factor::kPositiveDefinite;
    }
  }
  // Pivots at the rounding level of the largest diagonal entry mean "singular"; the scale is H's
  // own so that a uniformly small but definite H stays definite.
  double max_diag = 0.0;
  for (int i = 0; i < n; ++i) max_diag = std::max(max_diag, std::abs(H(i, i)));
  const double threshold = factor_pd_tol_ * max_diag;
  // Upper-triangular U with H + shift·I = UᵀU, column by column (contiguous dot products).
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < j; ++i) {
      const double dot = U_.col(i).head(i).dot(U_.col(j).head(i));
      U_(i, j) = (H(i, j) - dot) / U_(i, i);
    }
    const double pivot = H(j, j) + shift - U_.col(j).head(j).squaredNorm();
    if (!(pivot > threshold)) return fail;
    U_(j, j) = std::sqrt(pivot);
    for (int i = j + 1; i < n; ++i) U_(i, j) = 0.0;
  }
  return Factor::kPositiveDefinite;
}

bool QpSolver::lower_cholesky(const QpProblem& p, double shift) noexcept {
  const int n = dims_.n;
  const auto H = p.H();
  const double max_diag = H.diagonal().cwiseAbs().maxCoeff();
  const double threshold = factor_pd_tol_ * max_diag;
  const Eigen::Index ld = U_.outerStride();
  double* L = U_.data();
  // Envelope of L: the last row that can be nonzero in column k is H's last nonzero below the
  // diagonal or, if an earlier column's envelope reaches row k, that column's last row (fill
  // stays inside the envelope). The factorisation, the substitutions of factor_working_set() and
  // their zero tails then skip the rows below it (e.g. the whole-body QP's slack variables, whose
  // diagonal block of H is uncoupled: a 45 × 45 H is factored as 30 × 30 plus a diagonal).
  int* bottom = l_bottom_.data();
  int reach = -1;
  for (int k = 0; k < n; ++k) {
    const double* h = H.col(k).data();
    int b = n - 1;
    while (b > k && h[b] == 0.0) --b;
    if (reach >= k) b = std::max(b, reach);
    bottom[k] = b;
    reach = std::max(reach, b);
  }
  for (int j = 0; j < n; ++j) {
    const double* h = H.col(j).data();
    double* l = L + j * ld;
    const int b = bottom[j];
    for (int i = j; i <= b; ++i) l[i] = h[i];
    for (int i = b + 1; i < n; ++i) l[i] = 0.0;
    l[j] += shift;
  }
  if (n < kSparseRowMinN) {
    // Left-looking: column j of L from one matrix-vector product with the finished columns that
    // reach row j (L(j:b, top:j) L(j, top:j)ᵀ, top the first such column): one vectorised gemv
    // per column instead of a short axpy per pair of columns (the right-looking loop below costs
    // about 7 instructions per multiply-add at the whole-body QP's sizes).
    double* row = work_.data();
    int top = 0;
    for (int j = 0; j < n; ++j) {
      while (top < j && bottom[top] < j) ++top;
      double* lj = L + j * ld;
      const int b = bottom[j];
      const int len = b - j + 1;
      const int width = j - top;
      if (width > 0) {
        for (int k = top; k < j; ++k) row[k - top] = L[k * ld + j];
        using Block = Eigen::Map<const Eigen::MatrixXd, 0, Eigen::OuterStride<>>;
        const Block block(L + top * ld + j, len, width, Eigen::OuterStride<>(ld));
        Eigen::Map<Eigen::VectorXd>(lj + j, len).noalias() -=
            block * Eigen::Map<const Eigen::VectorXd>(row, width);
      }
      const double pivot = lj[j];
      if (!(pivot > threshold)) return false;
      const double d = std::sqrt(pivot);
      lj[j] = d;
      const double inv = 1.0 / d;
      for (int i = j + 1; i <= b; ++i) lj[i] *= inv;
    }
    return true;
  }
  for (int k = 0; k < n; ++k) {
    double* lk = L + k * ld;
    const double pivot = lk[k];
    if (!(pivot > threshold)) return false;
    const double d = std::sqrt(pivot);
    lk[k] = d;
    const double inv = 1.0 / d;
    const int b = bottom[k];
    for (int i = k + 1; i <= b; ++i) lk[i] *= inv;
    for (int j = k + 1; j <= b; ++j) {
      const double f = lk[j];
      if (f == 0.0) continue;
      double* lj = L + j * ld;
      for (int i = j; i <= b; ++i) lj[i] -= f * lk[i];
    }
  }
  return true;
}

bool QpSolver::definite(const QpProblem& p) noexcept {
  // The pivot test of cholesky(p, 0), leaving H = LLᵀ in the lower triangle of U_ (U_'s upper
  // triangle is left as it was, see factor_to_upper()).
  if (dims_.n == 0) return true;
  return lower_cholesky(p, 0.0);
}

void QpSolver::factor_to_upper() noexcept {
  // U = Lᵀ from definite()'s lower triangle, as cholesky() leaves it (upper, zero below).
  const int n = dims_.n;
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < j; ++i) U_(i, j) = U_(j, i);
  }
  for (int j = 0; j < n; ++j) {
    for (int i = j + 1; i < n; ++i) U_(i, j) = 0.0;
  }
}

void QpSolver::invert_factor() noexcept {
  const int n = dims_.n;
  const Eigen::Index ldu = U_.outerStride();
  const Eigen::Index ldj = J0_.outerStride();
  const double* U = U_.data();
  double* J0 = J0_.data();
  // First nonzero row of each column of U (the profile of a banded U is its band), so that the
  // updates below touch only the nonzero part of U's columns.
  int* top = nz_index_.data();
  for (int k = 0; k < n; ++k) {
    const double* uk = U + k * ldu;
    int t = 0;
    while (t < k && uk[t] == 0.0) ++t;
    top[k] = t;
  }
  // J0 = U⁻¹ (upper triangular): column j solves U x = e_j by column-oriented back substitution
  // (x_k = b_k / U_kk, then b[top_k, k) −= x_k U[top_k, k), k = j … 0; contiguous axpys).
  for (int j = 0; j < n; ++j) {
    double* x = J0 + j * ldj;
    for (int i = 0; i < n; ++i) x[i] = 0.0;
    x[j] = 1.0;
    for (int k = j; k >= 0; --k) {
      const double* uk = U + k * ldu;
      const double xk = x[k] / uk[k];
      x[k] = xk;
      for (int i = top[k]; i < k; ++i) x[i] -= xk * uk[i];
    }
  }
}

void QpSolver::mark(ActiveConstraint c, std::int8_t state) noexcept {
  const auto i = static_cast<std::size_t>(c.index);
  switch (c.kind) {
    case ActiveKind::kEquality: break;
    case ActiveKind::kLower: ineq_state_[i] = state; break;
    case ActiveKind::kUpper: ineq_state_[i] = static_cast<std::int8_t>(-state); break;
    case ActiveKind::kBoundLower: bound_state_[i] = state; break;
    case ActiveKind::kBoundUpper: bound_state_[i] = static_cast<std::int8_t>(-state); break;
  }
}

void QpSolver::reset_active() noexcept {
  q_ = 0;
  n_eq_active_ = 0;
  std::fill(ineq_state_.begin(), ineq_state_.end(), std::int8_t{0});
  std::fill(bound_state_.begin(), bound_state_.end(), std::int8_t{0});
  std::fill(eq_redundant_.begin(), eq_redundant_.end(), std::int8_t{0});
}

bool QpSolver::sparse_row_product(const double* row) noexcept {
  // d = Jᵀa for a row a with few nonzeros (the rows of sparse test sets such as Maros–Meszaros):
  // gathers of J's columns at the nonzeros, O(n·nnz) instead of the dense O(n²) product.
  const int n = dims_.n;
  if (n < kSparseRowMinN) return false;
  const int limit = n / kSparseRowDensity;
  int nnz = 0;
  for (int j = 0; j < n; ++j) {
    if (row[j] == 0.0) continue;
    if (nnz == limit) return false;
    nz_index_[static_cast<std::size_t>(nnz)] = j;
    nz_value_(nnz) = row[j];
    ++nnz;
  }
  const Eigen::Index ld = J_.outerStride();
  const double* J = J_.data();
  const int* idx = nz_index_.data();
  const double* val = nz_value_.data();
  double* d = d_.data();
  for (int k = 0; k < n; ++k) {
    const double* col = J + k * ld;
    double sum = 0.0;
    for (int t = 0; t < nnz; ++t) sum += val[t] * col[idx[t]];
    d[k] = sum;
  }
  return true;
}

void QpSolver::compute_d(const QpProblem& p, ActiveConstraint c) noexcept {
  const int n = dims_.n;
  const auto J = J_.topLeftCorner(n, n);
  auto d = d_.head(n);
  switch (c.kind) {
    case ActiveKind::kEquality:
      if (sparse_row_product(p.A().row(c.index).data())) return;
      break;
    case ActiveKind::kLower:
    case ActiveKind::kUpper:
      if (sparse_row_product(p.C().row(c.index).data())) {
        if (c.kind == ActiveKind::kUpper) d = -d;
        return;
      }
      break;
    default: break;
  }
  switch (c.kind) {
    case ActiveKind::kEquality:
      d.noalias() = J.transpose() * p.A().row(c.index).transpose();
      break;
    case ActiveKind::kLower:
      d.noalias() = J.transpose() * p.C().row(c.index).transpose();
      break;
    case ActiveKind::kUpper:
      d.noalias() = J.transpose() * p.C().row(c.index).transpose();
      d = -d;
      break;
    case ActiveKind::kBoundLower: d = J.row(c.index).transpose(); break;
    case ActiveKind::kBoundUpper: d = -J.row(c.index).transpose(); break;
  }
}

double QpSolver::slack(const QpProblem& p, ActiveConstraint c) const noexcept {
  const int n = dims_.n;
  const auto x = x_.head(n);
  switch (c.kind) {
    case ActiveKind::kEquality: return p.A().row(c.index).dot(x.transpose()) - p.b()(c.index);
    case ActiveKind::kLower: return p.C().row(c.index).dot(x.transpose()) - p.l()(c.index);
    case ActiveKind::kUpper: return p.u()(c.index) - p.C().row(c.index).dot(x.transpose());
    case ActiveKind::kBoundLower: return x(c.index) - p.x_lower()(c.index);
    case ActiveKind::kBoundUpper: return p.x_upper()(c.index) - x(c.index);
  }
  return 0.0;
}

double QpSolver::rhs(const QpProblem& p, ActiveConstraint c) const noexcept {
  switch (c.kind) {
    case ActiveKind::kEquality: return p.b()(c.index);
    case ActiveKind::kLower: return p.l()(c.index);
    case ActiveKind::kUpper: return -p.u()(c.index);
    case ActiveKind::kBoundLower: return p.x_lower()(c.index);
    case ActiveKind::kBoundUpper: return -p.x_upper()(c.index);
  }
  return 0.0;
}

double QpSolver::directions() noexcept {
  const int n = dims_.n;
  const int q = q_;
  const auto d2 = d_.segment(q, n - q);
  zdir_.head(n).noalias() = J_.block(0, q, n, n - q) * d2;
  r_.head(q) = d_.head(q);
  R_.topLeftCorner(q, q).triangularView<Eigen::Upper>().solveInPlace(r_.head(q));
  return d2.norm();
}

void QpSolver::add_to_factor(ActiveConstraint c, double multiplier, bool z_ready) noexcept {
  const int n = dims_.n;
  const int q = q_;
  const int m = n - q;
  // One Householder reflection P maps d(q..n-1) to β e_1; J2 ← J2 P keeps JᵀN = [R; 0].
  if (m > 1) {
    auto x = d_.segment(q, m);
    const double alpha = x(0);
    const double sigma = x.tail(m - 1).squaredNorm();
    if (sigma > 0.0) {
      const double norm = std::sqrt(alpha * alpha + sigma);
      const double beta = alpha >= 0.0 ? -norm : norm;
      const double tau = (beta - alpha) / beta;
      auto w = work_.head(n);
      if (z_ready) {
        // v = (x − β e₁)/(α − β), so J2 v = (J2 x − β J2 e₁)/(α − β) with J2 x = z from
        // directions(): no second product with J2.
        w = (tau / (alpha - beta)) * (zdir_.head(n) - beta * J_.col(q).head(n));
      }
      auto v = zdir_.head(m);  // scratch: v = x / (α − β), v(0) = 1
      v(0) = 1.0;
      v.tail(m - 1) = x.tail(m - 1) / (alpha - beta);
      if (!z_ready) {
        w.noalias() = J_.block(0, q, n, m) * v;
        w *= tau;
      }
      rank_one_update(J_.data() + static_cast<Eigen::Index>(q) * J_.outerStride(),
                      J_.outerStride(), n, m, w.data(), v.data());
      x(0) = beta;
      x.tail(m - 1).setZero();
    }
  }
  R_.col(q).head(q + 1) = d_.head(q + 1);
  active_[static_cast<std::size_t>(q)] = c;
  u_(q) = multiplier;
  mark(c, 1);
  q_ = q + 1;
}

void QpSolver::drop_from_factor(int k) noexcept {
  const int n = dims_.n;
  const int q = q_;
  mark(active_[static_cast<std::size_t>(k)], 0);
  for (int col = k; col < q - 1; ++col) {
    R_.col(col).head(col + 2) = R_.col(col + 1).head(col + 2);
    active_[static_cast<std::size_t>(col)] = active_[static_cast<std::size_t>(col + 1)];
    u_(col) = u_(col + 1);
  }
  // R is now upper Hessenberg from column k: rotate rows (j, j+1) back to triangular.
  for (int j = k; j < q - 1; ++j) {
    const double a = R_(j, j);
    const double b = R_(j + 1, j);
    if (b == 0.0) continue;
    const double h = std::sqrt(a * a + b * b);
    const double cs = a / h;
    const double sn = b / h;
    R_(j, j) = h;
    R_(j + 1, j) = 0.0;
    for (int col = j + 1; col < q - 1; ++col) {
      const double ra = R_(j, col);
      const double rb = R_(j + 1, col);
      R_(j, col) = cs * ra + sn * rb;
      R_(j + 1, col) = -sn * ra + cs * rb;
    }
    rotate_columns(J_, n, j, j + 1, cs, sn);
  }
  q_ = q - 1;
}

void QpSolver::save_active() noexcept {
  int count = 0;
  for (int k = n_eq_active_; k < q_; ++k) {
    final_active_[static_cast<std::size_t>(count++)] = active_[static_cast<std::size_t>(k)];
  }
  final_count_ = count;
}

bool QpSolver::recompute_primal_dual(Eigen::Ref<const Eigen::VectorXd> g) noexcept {
  // With JᵀN = [R; 0]: x = −J2 J2ᵀ g + J1 R⁻ᵀ b_A and u = R⁻¹(R⁻ᵀ b_A + J1ᵀ g) (exact KKT solve on
  // the active set, removes drift of the incremental updates).
  const int n = dims_.n;
  const int q = q_;
  const auto J = J_.topLeftCorner(n, n);
  auto jg = work_.head(n);
  jg.noalias() = J.transpose() * g;
  auto v = r_.head(q);
  for (int k = 0; k < q; ++k) v(k) = rhs_cache_(k);
  R_.topLeftCorner(q, q).triangularView<Eigen::Upper>().transpose().solveInPlace(v);
  d_.head(q) = v;
  d_.segment(q, n - q) = -jg.segment(q, n - q);
  x_.head(n).noalias() = J * d_.head(n);
  u_.head(q) = v + jg.head(q);
  R_.topLeftCorner(q, q).triangularView<Eigen::Upper>().solveInPlace(u_.head(q));
  return x_.head(n).allFinite() && u_.head(q).allFinite();
}

void QpSolver::load_sparse_rows(const QpProblem& p) noexcept {
  // C in compressed rows when it is sparse enough (every row at most n / kSparseRowDensity
  // nonzeros, n ≥ kSparseRowMinN): find_violated()'s C x then costs O(nnz) instead of O(n·n_ineq).
  const int n = dims_.n;
  const int m = dims_.n_ineq;
  c_sparse_ = false;
  if (n < kSparseRowMinN || m == 0 || c_ptr_.empty()) return;
  const int limit = n / kSparseRowDensity;
  int nnz = 0;
  c_ptr_[0] = 0;
  for (int i = 0; i < m; ++i) {
    const double* row = p.C().row(i).data();
    int in_row = 0;
    for (int j = 0; j < n; ++j) {
      if (row[j] == 0.0) continue;
      if (++in_row > limit) return;
      c_col_[static_cast<std::size_t>(nnz)] = j;
      c_val_[static_cast<std::size_t>(nnz)] = row[j];
      ++nnz;
    }
    c_ptr_[static_cast<std::size_t>(i) + 1] = nnz;
  }
  c_sparse_ = true;
}

bool QpSolver::find_violated(const QpProblem& p, double tol, ActiveConstraint& out) noexcept {
  const int n = dims_.n;
  const int m = dims_.n_ineq;
  const auto x = x_.head(n);
  double best = 0.0;
  bool found = false;
  if (m > 0) {
    auto cx = cx_.head(m);
    if (c_sparse_) {
      const int* ptr = c_ptr_.data();
      const int* col = c_col_.data();
      const double* val = c_val_.data();
      const double* xp = x.data();
      for (int i = 0; i < m; ++i) {
        double sum = 0.0;
        for (int t = ptr[i]; t < ptr[i + 1]; ++t) sum += val[t] * xp[col[t]];
        cx(i) = sum;
      }
    } else {
      cx.noalias() = p.C() * x;
    }
    const auto l = p.l();
    const auto u = p.u();
    for (int i = 0; i < m; ++i) {
      if (ineq_state_[static_cast<std::size_t>(i)] != 0) continue;
      const double norm = std::max(row_norm_(i), 1e-300);
      if (l(i) > -kInf) {
        const double s = cx(i) - l(i);
        if (s < -tol * (1.0 + std::abs(l(i))) && s / norm < best) {
          best = s / norm;
          out = {ActiveKind::kLower, i};
          found = true;
        }
      }
      if (u(i) < kInf) {
        const double s = u(i) - cx(i);
        if (s < -tol * (1.0 + std::abs(u(i))) && s / norm < best) {
          best = s / norm;
          out = {ActiveKind::kUpper, i};
          found = true;
        }
      }
    }
  }
  const auto lo = p.x_lower();
  const auto hi = p.x_upper();
  for (int j = 0; j < n; ++j) {
    if (bound_state_[static_cast<std::size_t>(j)] != 0) continue;
    if (lo(j) > -kInf) {
      const double s = x(j) - lo(j);
      if (s < -tol * (1.0 + std::abs(lo(j))) && s < best) {
        best = s;
        out = {ActiveKind::kBoundLower, j};
        found = true;
      }
    }
    if (hi(j) < kInf) {
      const double s = hi(j) - x(j);
      if (s < -tol * (1.0 + std::abs(hi(j))) && s < best) {
        best = s;
        out = {ActiveKind::kBoundUpper, j};
        found = true;
      }
    }
  }
  return found;
}

bool QpSolver::same_working_set() const noexcept {
  if (prox_count_ != q_) return false;
  for (int k = 0; k < prox_count_; ++k) {
    const ActiveConstraint c = prox_active_[static_cast<std::size_t>(k)];
    const auto i = static_cast<std::size_t>(c.index);
    bool active = true;
    switch (c.kind) {
      case ActiveKind::kEquality: break;
      case ActiveKind::kLower: active = ineq_state_[i] == 1; break;
      case ActiveKind::kUpper: active = ineq_state_[i] == -1; break;
      case ActiveKind::kBoundLower: active = bound_state_[i] == 1; break;
      case ActiveKind::kBoundUpper: active = bound_state_[i] == -1; break;
    }
    if (!active) return false;
  }
  return true;
}

bool QpSolver::solve_working_set(const QpProblem& p, const QpSettings& s) noexcept {
  const int n = dims_.n;
  const int q = q_;
  const int m = n - q;
  const double rho = factor_rho_;
  const auto J = J_.topLeftCorner(n, n);
  auto x = x_.head(n);
  // Particular solution of the active constraints: x = J1 R⁻ᵀ b_A.
  auto v = r_.head(q);
  for (int k = 0; k < q; ++k) v(k) = rhs(p, active_[static_cast<std::size_t>(k)]);
  R_.topLeftCorner(q, q).triangularView<Eigen::Upper>().transpose().solveInPlace(v);
  x.noalias() = J.leftCols(q) * v;
  auto grad = work_.head(n);
  if (m > 0) {
    // Reduced Hessian J2ᵀ H J2 = I − ρ J2ᵀJ2 (Jᵀ(H + ρI)J = I), factored in place (lower L Lᵀ).
    const auto J2 = J.rightCols(m);
    auto B = B_.topLeftCorner(m, m);
    B.noalias() = J2.transpose() * J2;
    B *= -rho;
    B.diagonal().array() += 1.0;
    for (int j = 0; j < m; ++j) {
      const double pivot = B(j, j) - B.row(j).head(j).squaredNorm();
      // A flat direction inside the working set: x is not determined by it.
      if (!(pivot > 1e-10)) return false;
      const double l = std::sqrt(pivot);
      B(j, j) = l;
      for (int i = j + 1; i < m; ++i) B(i, j) = (B(i, j) - B.row(i).head(j).dot(B.row(j).head(j))) / l;
    }
    const auto L = B.triangularView<Eigen::Lower>();
    auto rg = zdir_.head(m);
    // Newton step on the working set plus one refinement step against the rounding of B.
    for (int pass = 0; pass < 2; ++pass) {
      grad.noalias() = p.H() * x;
      grad += p.g();
      rg.noalias() = J2.transpose() * grad;
      L.solveInPlace(rg);
      L.transpose().solveInPlace(rg);
      x.noalias() -= J2 * rg;
    }
  }
  for (int k = n_eq_active_; k < q; ++k) {
    const ActiveConstraint c = active_[static_cast<std::size_t>(k)];
    if (c.kind == ActiveKind::kBoundLower) x(c.index) = p.x_lower()(c.index);
    if (c.kind == ActiveKind::kBoundUpper) x(c.index) = p.x_upper()(c.index);
  }
  // Multipliers from H x + g = N u: R u = J1ᵀ(H x + g).
  grad.noalias() = p.H() * x;
  grad += p.g();
  auto u = u_.head(q);
  u.noalias() = J.leftCols(q).transpose() * grad;
  R_.topLeftCorner(q, q).triangularView<Eigen::Upper>().solveInPlace(u);
  if (!x.allFinite() || !u.allFinite()) return false;
  // KKT test of the original problem: multiplier signs, stationarity, then primal feasibility.
  const double scale = 1.0 + grad.lpNorm<Eigen::Infinity>() + p.g().lpNorm<Eigen::Infinity>();
  for (int k = n_eq_active_; k < q; ++k) {
    if (u(k) < -1e-9 * scale) return false;
  }
  auto res = d_.head(n);
  res = grad;
  for (int k = 0; k < q; ++k) {
    const ActiveConstraint c = active_[static_cast<std::size_t>(k)];
    switch (c.kind) {
      case ActiveKind::kEquality: res -= u(k) * p.A().row(c.index).transpose(); break;
      case ActiveKind::kLower: res -= u(k) * p.C().row(c.index).transpose(); break;
      case ActiveKind::kUpper: res += u(k) * p.C().row(c.index).transpose(); break;
      case ActiveKind::kBoundLower: res(c.index) -= u(k); break;
      case ActiveKind::kBoundUpper: res(c.index) += u(k); break;
    }
  }
  if (n > 0 && !(res.lpNorm<Eigen::Infinity>() <= 1e-9 * scale)) return false;
  ActiveConstraint violated{};
  return !find_violated(p, s.feasibility_tol, violated);
}

void QpSolver::solve_factored(Eigen::Ref<const Eigen::VectorXd> gv,
                              Eigen::Ref<const Eigen::VectorXd> bv, Eigen::Ref<Eigen::VectorXd> xo,
                              Eigen::Ref<Eigen::VectorXd> uo) noexcept {
  // The formula of recompute_primal_dual() for any right-hand side (gv, bv).
  const int n = dims_.n;
  const int q = q_;
  const auto J = J_.topLeftCorner(n, n);
  auto jg = jg_.head(n);
  jg.noalias() = J.transpose() * gv;
  auto v = v_.head(q);
  v = bv;
  const auto R = R_.topLeftCorner(q, q).triangularView<Eigen::Upper>();
  R.transpose().solveInPlace(v);
  auto d = d_.head(n);
  d.head(q) = v;
  d.tail(n - q) = -jg.tail(n - q);
  xo.noalias() = J * d;
  uo = v + jg.head(q);
  R.solveInPlace(uo);
}

bool QpSolver::load_working_set(const QpProblem& p, int q) noexcept {
  // The working set active_[0, q) (e.g. the previous solve's, its states still marked) as rows of
  // the new problem: N (normals as rows, sides with their sign) and b_W.
  const int n = dims_.n;
  q_ = q;
  auto b_w = rhs_cache_.head(q);
  auto N = Nt_.topLeftCorner(q, n);
  for (int k = 0; k < q; ++k) {
    const ActiveConstraint c = active_[static_cast<std::size_t>(k)];
    const double r = rhs(p, c);
    if (!std::isfinite(r)) return false;  // that side is no longer a constraint
    b_w(k) = r;
    auto row = N.row(k);
    switch (c.kind) {
      case ActiveKind::kEquality: row = p.A().row(c.index); break;
      case ActiveKind::kLower: row = p.C().row(c.index); break;
      case ActiveKind::kUpper: row = -p.C().row(c.index); break;
      case ActiveKind::kBoundLower:
        row.setZero();
        row(c.index) = 1.0;
        break;
      case ActiveKind::kBoundUpper:
        row.setZero();
        row(c.index) = -1.0;
        break;
    }
  }
  return true;
}

bool QpSolver::refine_on_previous_factor(const QpProblem& p, const QpSettings& s) noexcept {
  // The previous solve left J, R with Jᵀ H_f J = I and Jᵀ N_f = [R; 0] for its H_f and active
  // normals N_f. The KKT system of the new problem on the same working set,
  //   H x + g = N u,  Nᵀ x = b_W,
  // is solved by iterative refinement with that factorisation as the solver of a nearby system:
  // (x, u) ← (x, u) + S(H x + g − N u, b_W − Nᵀ x), S the exact solve with H_f, N_f. It converges
  // when the data changed little since the factorisation; true if the residual reaches the
  // rounding level within the step limit.
  const int n = dims_.n;
  const int q = q_;
  const auto b_w = rhs_cache_.head(q);
  const auto N = Nt_.topLeftCorner(q, n);
  auto x = x_.head(n);
  auto u = u_.head(q);
  auto rs = res_s_.head(n);
  auto rp = res_p_.head(q);
  auto dx = dx_.head(n);
  auto du = du_.head(q);
  const auto g = p.g();
  const auto H = p.H();
  solve_factored(g, b_w, x, u);
  const double g_norm = n > 0 ? g.lpNorm<Eigen::Infinity>() : 0.0;
  const double b_norm = q > 0 ? b_w.lpNorm<Eigen::Infinity>() : 0.0;
  double previous = kInf;
  for (int step = 0;; ++step) {
    rs.noalias() = H * x;
    const double hx_norm = n > 0 ? rs.lpNorm<Eigen::Infinity>() : 0.0;
    rs += g;
    rs.noalias() -= N.transpose() * u;
    rp = b_w;
    rp.noalias() -= N * x;
    const double e_s = n > 0 ? rs.lpNorm<Eigen::Infinity>() / (1.0 + g_norm + hx_norm) : 0.0;
    const double e_p = q > 0 ? rp.lpNorm<Eigen::Infinity>() / (1.0 + b_norm) : 0.0;
    const double e = std::max(e_s, e_p);
    if (!std::isfinite(e)) return false;
    if (e <= kRefinementTol) {
      info_.refinement_steps = step;
      return true;
    }
    // Too far from the factored problem: refactor instead. The error contracts by about the same
    // factor every step, so after the first step the number of steps to the tolerance is known:
    // stop as soon as it exceeds the limit (no steps wasted before the refactorisation).
    if (step >= s.warm_refinement_steps) return false;
    if (step > 0) {
      const double ratio = e / previous;
      if (!(ratio < 0.5)) return false;
      if (step + std::log(kRefinementTol / e) / std::log(ratio) > s.warm_refinement_steps + 0.5) {
        return false;
      }
    }
    previous = e;
    solve_factored(rs, rp, dx, du);
    x += dx;
    u += du;
  }
}

bool QpSolver::factor_working_set(const QpSettings& s, Eigen::Ref<const Eigen::VectorXd> g) noexcept {
  // Direct solve of H x + g = N u, Nᵀx = b_W with H = LLᵀ (L in U_'s lower triangle, from
  // definite()): W = L⁻¹N = Q [R; 0] (Householder QR, reflectors stored below R's diagonal in
  // B_), then with ĝ = L⁻¹g and c = Qᵀĝ:  u = R⁻¹(R⁻ᵀb_W + c₁),  x = L⁻ᵀ Q [R⁻ᵀb_W; −c₂]
  // (the formula of recompute_primal_dual() with J = L⁻ᵀQ, without forming J).
  const int n = dims_.n;
  const int q = q_;
  const Eigen::Index ld = U_.outerStride();
  const double* L = U_.data();
  // y ← L⁻¹ y (column-oriented forward substitution; leading zeros, e.g. of a bound's normal,
  // cost nothing).
  // Column i of L is zero below l_bottom_[i] (lower_cholesky()).
  const int* bottom = l_bottom_.data();
  const auto forward = [&](double* y) noexcept {
    for (int i = 0; i < n; ++i) {
      const double* li = L + i * ld;
      const double t = y[i] / li[i];
      y[i] = t;
      if (t == 0.0) continue;
      const int b = bottom[i];
      for (int r = i + 1; r <= b; ++r) y[r] -= t * li[r];
    }
  };
  auto W = B_.topLeftCorner(n, q);
  W = Nt_.topLeftCorner(q, n).transpose();
  for (int k = 0; k < q; ++k) forward(W.col(k).data());
  auto tau = du_.head(q);
  for (int k = 0; k < q; ++k) {
    const int m = n - k;
    auto col = W.col(k).tail(m);
    const double alpha = col(0);
    const double sigma = col.tail(m - 1).squaredNorm();
    const double norm = std::sqrt(alpha * alpha + sigma);
    // Dependent on the earlier normals (the test of the dual method, ‖d₂‖ ≤ dependency_tol·‖d‖,
    // ‖d‖ = ‖W_k‖): this working set is not regular for the new problem.
    const double full = std::sqrt(norm * norm + W.col(k).head(k).squaredNorm());
    if (!(norm > s.dependency_tol * full)) return false;
    if (sigma == 0.0) {
      tau(k) = 0.0;
      continue;
    }
    const double beta = alpha >= 0.0 ? -norm : norm;
    const double tk = (beta - alpha) / beta;
    tau(k) = tk;
    const double scale = 1.0 / (alpha - beta);
    double* v = col.data();  // v = [1; col.tail / (α − β)], stored below the diagonal
    for (int i = 1; i < m; ++i) v[i] *= scale;
    v[0] = beta;
    // Apply I − τ v vᵀ to the remaining columns.
    for (int c = k + 1; c < q; ++c) {
      double* w = W.col(c).data() + k;
      const double dot = tk * (w[0] + dot_n(v + 1, w + 1, m - 1));
      w[0] -= dot;
      for (int i = 1; i < m; ++i) w[i] -= dot * v[i];
    }
  }
  solve_qr(g, rhs_cache_.head(q), x_.head(n), u_.head(q));
  return x_.head(n).allFinite() && u_.head(q).allFinite();
}

void QpSolver::solve_qr(Eigen::Ref<const Eigen::VectorXd> gv, Eigen::Ref<const Eigen::VectorXd> bv,
                        Eigen::Ref<Eigen::VectorXd> xo, Eigen::Ref<Eigen::VectorXd> uo) noexcept {
  // H x + gv = N u, Nᵀx = bv with factor_working_set()'s factorisation (L in U_, the QR of L⁻¹N
  // in B_ with τ in du_): u = R⁻¹(R⁻ᵀbv + c₁), x = L⁻ᵀ Q [R⁻ᵀbv; −c₂], c = QᵀL⁻¹gv.
  const int n = dims_.n;
  const int q = q_;
  const Eigen::Index ld = U_.outerStride();
  const double* L = U_.data();
  const int* bottom = l_bottom_.data();
  const auto W = B_.topLeftCorner(n, q);
  const auto tau = du_.head(q);
  const auto reflect = [&](double* y, int k) noexcept {  // y ← (I − τ_k v_k v_kᵀ) y
    const double* v = W.col(k).data() + k;
    double* seg = y + k;
    const int m = n - k;
    const double dot = tau(k) * (seg[0] + dot_n(v + 1, seg + 1, m - 1));
    seg[0] -= dot;
    for (int i = 1; i < m; ++i) seg[i] -= dot * v[i];
  };
  auto c = jg_.head(n);
  c = gv;
  for (int i = 0; i < n; ++i) {  // c ← L⁻¹c (column-oriented, L's column i zero below bottom[i])
    const double* li = L + i * ld;
    const double t = c(i) / li[i];
    c(i) = t;
    if (t == 0.0) continue;
    for (int r = i + 1; r <= bottom[i]; ++r) c(r) -= t * li[r];
  }
  for (int k = 0; k < q; ++k) reflect(c.data(), k);
  const auto R = W.topRows(q).triangularView<Eigen::Upper>();
  auto v = v_.head(q);
  v = bv;
  R.transpose().solveInPlace(v);
  uo = v + c.head(q);
  R.solveInPlace(uo);
  xo.head(q) = v;
  xo.tail(n - q) = -c.tail(n - q);
  for (int k = q - 1; k >= 0; --k) reflect(xo.data(), k);
  // x ← L⁻ᵀ x (back substitution, contiguous dot products with L's columns).
  double* xp = xo.data();
  for (int i = n - 1; i >= 0; --i) {
    const double* li = L + i * ld;
    const double t = xp[i] - dot_n(li + i + 1, xp + i + 1, bottom[i] - i);
    xp[i] = t / li[i];
  }
}

bool QpSolver::solve_correction(Eigen::Ref<const Eigen::VectorXd> rs,
                                Eigen::Ref<const Eigen::VectorXd> rp, Eigen::Ref<Eigen::VectorXd> dx,
                                Eigen::Ref<Eigen::VectorXd> du) noexcept {
  switch (final_factor_) {
    case FinalFactor::kJ: solve_factored(rs, rp, dx, du); break;
    case FinalFactor::kQr: solve_qr(rs, rp, dx, du); break;
    case FinalFactor::kNone: return false;
  }
  return dx.allFinite() && du.allFinite();
}

bool QpSolver::solve_equalities_first(const QpProblem& p, const QpSettings& s,
                                      QpStatus& status) noexcept {
  // The equality-constrained problem min ½xᵀHx + gᵀx s.t. Ax = b by its KKT system (the direct
  // working-set solve with the equality rows as the working set): L⁻¹Aᵀ (n_eq forward
  // substitutions) and its Householder QR cost ≈ n²q/2 + q²(n − q/3) instead of the n_eq
  // products Jᵀa (n² each) and Householder updates of J (2n(n − k) each) of the dual method,
  // and J0 = L⁻ᵀ (n³/6) is not needed. On the whole-body QPs of a walk that solution is the
  // optimum in nearly every cycle (no inequality active).
  const int n = dims_.n;
  const int q = dims_.n_eq;
  reset_active();
  for (int k = 0; k < q; ++k) active_[static_cast<std::size_t>(k)] = {ActiveKind::kEquality, k};
  if (!load_working_set(p, q) || !factor_working_set(s, p.g())) {
    // Dependent rows (or a non-finite result): the dual method's equality phase drops the
    // consistent ones and detects the inconsistent ones.
    q_ = 0;
    return false;
  }
  n_eq_active_ = q;
  j_formed_ = false;
  ActiveConstraint violated{};
  if (!find_violated(p, s.feasibility_tol, violated)) {
    save_active();
    status = QpStatus::kOptimal;
    return true;
  }
  // Something is violated: the main loop needs J = L⁻ᵀQ and R. J0 = L⁻ᵀ (kept for factor reuse as
  // in a dual solve), then J = J0 H_0 ⋯ H_{q−1} with the QR's reflectors (stored in B_ below R,
  // τ in du_), each applied to columns k…n−1: J_k ← J_k − (τ J_k v) vᵀ.
  const auto W = B_.topLeftCorner(n, q);
  for (int k = 0; k < q; ++k) {
    for (int i = 0; i <= k; ++i) R_(i, k) = W(i, k);
  }
  factor_to_upper();
  invert_factor();
  if (!J0_.topLeftCorner(n, n).allFinite()) {
    status = QpStatus::kNumericalFailure;
    return true;
  }
  factor_n_ = n;
  J_.topLeftCorner(n, n) = J0_.topLeftCorner(n, n);
  const Eigen::Index ld = J_.outerStride();
  for (int k = 0; k < q; ++k) {
    const double tk = du_(k);
    if (tk == 0.0) continue;
    const int m = n - k;
    auto v = zdir_.head(m);
    v(0) = 1.0;
    v.tail(m - 1) = W.col(k).segment(k + 1, m - 1);
    auto w = work_.head(n);
    w.noalias() = J_.block(0, k, n, m) * v;
    w *= tk;
    rank_one_update(J_.data() + static_cast<Eigen::Index>(k) * ld, ld, n, m, w.data(), v.data());
  }
  j_formed_ = true;
  const int max_iter = s.max_iterations > 0
                           ? s.max_iterations
                           : 10 * (2 * n + dims_.n_eq + dims_.n_ineq) + 100;
  status = run_main_loop(p, p.g(), max_iter, s.dependency_tol, s.feasibility_tol);
  return true;
}

bool QpSolver::optimal_on_working_set(const QpProblem& p, const QpSettings& s) noexcept {
  // Optimality on the new problem: inequality multipliers ≥ 0 (to rounding), nothing violated,
  // dependent equality rows still consistent.
  const int n = dims_.n;
  const int q = q_;
  auto x = x_.head(n);
  const auto u = u_.head(q);
  const double g_norm = n > 0 ? p.g().lpNorm<Eigen::Infinity>() : 0.0;
  const double u_tol = kRefinementTol * (1.0 + g_norm);
  for (int k = n_eq_active_; k < q; ++k) {
    if (!(u(k) >= -u_tol)) return false;
  }
  for (int k = n_eq_active_; k < q; ++k) {
    const ActiveConstraint c = active_[static_cast<std::size_t>(k)];
    if (c.kind == ActiveKind::kBoundLower) x(c.index) = p.x_lower()(c.index);
    if (c.kind == ActiveKind::kBoundUpper) x(c.index) = p.x_upper()(c.index);
  }
  ActiveConstraint violated{};
  if (find_violated(p, s.feasibility_tol, violated)) return false;
  int redundant = 0;
  for (int i = 0; i < dims_.n_eq; ++i) {
    if (eq_redundant_[static_cast<std::size_t>(i)] == 0) continue;
    ++redundant;
    if (std::abs(slack(p, {ActiveKind::kEquality, i})) >
        s.feasibility_tol * (1.0 + std::abs(p.b()(i)))) {
      return false;
    }
  }
  info_.redundant_equalities = redundant;
  return true;
}

QpStatus QpSolver::run_dual(const QpProblem& p, const QpSettings& s, bool warm,
                            Eigen::Ref<const Eigen::VectorXd> g, bool resume) noexcept {
  const int n = dims_.n;
  const int n_eq = dims_.n_eq;
  const int n_ineq = dims_.n_ineq;
  const double dep_tol = s.dependency_tol;
  const double feas_tol = s.feasibility_tol;
  const int max_iter =
      s.max_iterations > 0 ? s.max_iterations : 10 * (2 * n + n_eq + n_ineq) + 100;

  if (resume) {
    // Next proximal step of the same problem: J_, R_ and the working set of the last run belong
    // to the same H + ρI and normals (only g changed), so the run starts on them as they are, the
    // state a warm start would rebuild with q factor updates (the equalities' consistency was
    // checked by the first run).
    if (q_ > 0) {
      for (int k = 0; k < q_; ++k) rhs_cache_(k) = rhs(p, active_[static_cast<std::size_t>(k)]);
      if (!recompute_primal_dual(g)) return QpStatus::kNumericalFailure;
    } else {
      work_.head(n).noalias() = J_.topLeftCorner(n, n).transpose() * g;
      x_.head(n).noalias() = -(J_.topLeftCorner(n, n) * work_.head(n));
    }
    return run_main_loop(p, g, max_iter, dep_tol, feas_tol);
  }

  J_.topLeftCorner(n, n) = J0_.topLeftCorner(n, n);
  reset_active();
  // Unconstrained minimum x = −H⁻¹g = −J0 J0ᵀ g.
  work_.head(n).noalias() = J_.topLeftCorner(n, n).transpose() * g;
  x_.head(n).noalias() = J_.topLeftCorner(n, n) * work_.head(n);
  x_.head(n) = -x_.head(n);

  // Equalities first (never dropped), then the warm-start set, all as equalities. Only the
  // factorisation is updated here; x and the multipliers follow from one exact solve below.
  for (int i = 0; i < n_eq; ++i) {
    const ActiveConstraint c{ActiveKind::kEquality, i};
    compute_d(p, c);
    const double d_norm = d_.head(n).norm();
    if (q_ >= n || d_.segment(q_, n - q_).norm() <= dep_tol * d_norm) {
      eq_redundant_[static_cast<std::size_t>(i)] = 1;  // consistency checked below
      ++info_.redundant_equalities;
      continue;
    }
    add_to_factor(c, 0.0);
    ++n_eq_active_;
  }
  if (warm) {
    for (int k = 0; k < final_count_ && q_ < n; ++k) {
      const ActiveConstraint c = final_active_[static_cast<std::size_t>(k)];
      if (c.index < 0) continue;
      const auto i = static_cast<std::size_t>(c.index);
      bool valid = false;
      switch (c.kind) {
        case ActiveKind::kEquality: break;
        case ActiveKind::kLower:
          valid = c.index < n_ineq && p.l()(c.index) > -kInf && ineq_state_[i] == 0;
          break;
        case ActiveKind::kUpper:
          valid = c.index < n_ineq && p.u()(c.index) < kInf && ineq_state_[i] == 0;
          break;
        case ActiveKind::kBoundLower:
          valid = c.index < n && p.x_lower()(c.index) > -kInf && bound_state_[i] == 0;
          break;
        case ActiveKind::kBoundUpper:
          valid = c.index < n && p.x_upper()(c.index) < kInf && bound_state_[i] == 0;
          break;
      }
      if (!valid) continue;
      compute_d(p, c);
      const double d_norm = d_.head(n).norm();
      if (d_.segment(q_, n - q_).norm() <= dep_tol * d_norm) continue;
      add_to_factor(c, 0.0);
      ++info_.warm_start_adds;
    }
  }
  if (q_ > 0) {
    for (int k = 0; k < q_; ++k) rhs_cache_(k) = rhs(p, active_[static_cast<std::size_t>(k)]);
    if (!recompute_primal_dual(g)) return QpStatus::kNumericalFailure;
  }
  // A dependent equality row is determined by the independent ones: consistent or infeasible.
  for (int i = 0; i < n_eq; ++i) {
    if (eq_redundant_[static_cast<std::size_t>(i)] != 0 &&
        std::abs(slack(p, {ActiveKind::kEquality, i})) > feas_tol * (1.0 + std::abs(p.b()(i)))) {
      return QpStatus::kInfeasible;
    }
  }
  return run_main_loop(p, g, max_iter, dep_tol, feas_tol);
}

QpStatus QpSolver::run_main_loop(const QpProblem& p, Eigen::Ref<const Eigen::VectorXd> g,
                                 int max_iter, double dep_tol, double feas_tol) noexcept {
  const int n = dims_.n;
  {
    // Warm start or resumed run: release the most negative multiplier and step back to its zero
    // (the GI step reversed).
    for (;;) {
      int k = -1;
      double most = 0.0;
      for (int j = n_eq_active_; j < q_; ++j) {
        if (u_(j) < most) {
          most = u_(j);
          k = j;
        }
      }
      if (k < 0) break;
      const ActiveConstraint c = active_[static_cast<std::size_t>(k)];
      drop_from_factor(k);
      compute_d(p, c);
      (void)directions();
      x_.head(n) -= most * zdir_.head(n);
      u_.head(q_) += most * r_.head(q_);
    }
  }

  // Goldfarb–Idnani main loop.
  bool polished = false;
  for (;;) {
    ActiveConstraint np{};
    if (!find_violated(p, feas_tol, np)) {
      if (polished) break;
      for (int k = 0; k < q_; ++k) rhs_cache_(k) = rhs(p, active_[static_cast<std::size_t>(k)]);
      if (!recompute_primal_dual(g)) return QpStatus::kNumericalFailure;
      polished = true;
      continue;
    }
    polished = false;
    double u_new = 0.0;  // multiplier of the constraint being added
    for (;;) {
      if (iterations_ >= max_iter) return QpStatus::kIterationLimit;
      compute_d(p, np);
      const double d_norm = d_.head(n).norm();
      const double d2 = directions();
      const bool dependent = d2 <= dep_tol * d_norm;
      // Dual step: largest t keeping active inequality multipliers ≥ 0.
      double t1 = kInf;
      int k_drop = -1;
      double r_max = 0.0;
      for (int j = n_eq_active_; j < q_; ++j) r_max = std::max(r_max, std::abs(r_(j)));
      const double r_tiny = 1e-14 * r_max;
      for (int j = n_eq_active_; j < q_; ++j) {
        if (r_(j) > r_tiny) {
          const double t = u_(j) / r_(j);
          if (t < t1) {
            t1 = t;
            k_drop = j;
          }
        }
      }
      // Primal step: full step makes the new constraint active.
      const double t2 = dependent ? kInf : -slack(p, np) / (d2 * d2);
      if (t1 == kInf && t2 == kInf) return QpStatus::kInfeasible;
      ++iterations_;
      if (t1 < t2) {
        if (!dependent) x_.head(n) += t1 * zdir_.head(n);
        u_.head(q_) -= t1 * r_.head(q_);
        u_new += t1;
        drop_from_factor(k_drop);
        continue;
      }
      x_.head(n) += t2 * zdir_.head(n);
      u_.head(q_) -= t2 * r_.head(q_);
      u_new += t2;
      if (!std::isfinite(u_new) || !std::isfinite(t2)) {
        return QpStatus::kNumericalFailure;
      }
      add_to_factor(np, u_new, /*z_ready=*/true);
      break;
    }
  }
  // Active bounds hold exactly (the polished x meets them only to rounding relative to ‖x‖).
  for (int k = n_eq_active_; k < q_; ++k) {
    const ActiveConstraint c = active_[static_cast<std::size_t>(k)];
    if (c.kind == ActiveKind::kBoundLower) x_(c.index) = p.x_lower()(c.index);
    if (c.kind == ActiveKind::kBoundUpper) x_(c.index) = p.x_upper()(c.index);
  }
  save_active();
  return QpStatus::kOptimal;
}

void QpSolver::finish(const QpProblem& p) noexcept {
  const int n = dims_.n;
  const int n_eq = dims_.n_eq;
  const int m = dims_.n_ineq;
  auto y = y_.head(n_eq);
  auto z = z_.head(m);
  auto w = w_.head(n);
  y.setZero();
  z.setZero();
  w.setZero();
  for (int k = 0; k < q_; ++k) {
    const ActiveConstraint c = active_[static_cast<std::size_t>(k)];
    const double uk = u_(k);
    switch (c.kind) {
      case ActiveKind::kEquality: y(c.index) = uk; break;
      case ActiveKind::kLower: z(c.index) = uk; break;
      case ActiveKind::kUpper: z(c.index) = -uk; break;
      case ActiveKind::kBoundLower: w(c.index) = uk; break;
      case ActiveKind::kBoundUpper: w(c.index) = -uk; break;
    }
  }
  info_.active_count = q_;
  if (inner_mode_) return;  // the outer solver reports on the original problem
  const auto x = x_.head(n);
  auto hx = work_.head(n);
  hx.noalias() = p.H() * x;
  info_.objective = 0.5 * x.dot(hx) + p.g().dot(x);

  KktResiduals& kkt = info_.kkt;
  kkt = {};
  hx += p.g();
  hx.noalias() -= p.A().transpose() * y;
  hx.noalias() -= p.C().transpose() * z;
  hx -= w;
  kkt.stationarity = n > 0 ? hx.lpNorm<Eigen::Infinity>() : 0.0;
  if (n_eq > 0) {
    auto ax = cx_.head(n_eq);
    ax.noalias() = p.A() * x;
    ax -= p.b();
    kkt.primal_eq = ax.lpNorm<Eigen::Infinity>();
  }
  // Shared check of one two-sided row with value v, bounds [lo, hi] and signed multiplier mu.
  auto row = [&kkt](double v, double lo, double hi, double mu) noexcept {
    kkt.primal_ineq = std::max({kkt.primal_ineq, lo - v, v - hi});
    if (mu > 0.0) {
      if (lo > -kInf) {
        kkt.complementarity = std::max(kkt.complementarity, mu * std::abs(v - lo));
      } else {
        kkt.dual = std::max(kkt.dual, mu);
      }
    } else if (mu < 0.0) {
      if (hi < kInf) {
        kkt.complementarity = std::max(kkt.complementarity, -mu * std::abs(hi - v));
      } else {
        kkt.dual = std::max(kkt.dual, -mu);
      }
    }
  };
  if (m > 0) {
    auto cx = cx_.head(m);
    cx.noalias() = p.C() * x;
    for (int i = 0; i < m; ++i) row(cx(i), p.l()(i), p.u()(i), z(i));
  }
  for (int j = 0; j < n; ++j) row(x(j), p.x_lower()(j), p.x_upper()(j), w(j));
}

int QpSolver::find_singletons(const QpProblem& p) noexcept {
  constexpr double kPivotFraction = 1e-3;  // |a_rj| against max_k |a_rk|: bounded fill-in weights
  const int n = dims_.n;
  const int n_eq = dims_.n_eq;
  const int m = dims_.n_ineq;
  const auto A = p.A();
  const auto H = p.H();
  const auto C = p.C();
  int* count = col_count_.data();
  for (int j = 0; j < n; ++j) count[j] = 0;
  for (int i = 0; i < n_eq; ++i) {
    row_var_[static_cast<std::size_t>(i)] = -1;
    const double* a = A.row(i).data();  // row-major: contiguous
    for (int j = 0; j < n; ++j) count[j] += a[j] != 0.0 ? 1 : 0;
  }
  for (int j = 0; j < n; ++j) {
    const auto js = static_cast<std::size_t>(j);
    elim_row_[js] = -1;
    if (count[j] != 1 || p.x_lower()(j) > -kInf || p.x_upper()(j) < kInf || !(H(j, j) >= 0.0))
      continue;
    const auto hj = H.col(j);  // H is symmetric (checked): its column is its row
    if ((j > 0 && (hj.head(j).array() != 0.0).any()) ||
        (j + 1 < n && (hj.tail(n - j - 1).array() != 0.0).any())) {
      continue;
    }
    bool coupled = false;
    for (int r = 0; r < m && !coupled; ++r) coupled = C(r, j) != 0.0;
    if (coupled) continue;
    int i = 0;
    while (A(i, j) == 0.0) ++i;
    const double a = std::abs(A(i, j));
    if (a < kPivotFraction * A.row(i).cwiseAbs().maxCoeff()) continue;
    int& taken = row_var_[static_cast<std::size_t>(i)];
    if (taken >= 0) {
      if (std::abs(A(i, taken)) >= a) continue;  // one variable per row: the larger coefficient
      elim_row_[static_cast<std::size_t>(taken)] = -1;
    }
    taken = j;
    elim_row_[js] = i;
  }
  int kept = 0;
  for (int j = 0; j < n; ++j) {
    if (elim_row_[static_cast<std::size_t>(j)] < 0) kept_[static_cast<std::size_t>(kept++)] = j;
  }
  // Keep at least one variable (the reduced solve of an empty problem is not worth a path).
  return kept > 0 ? n - kept : 0;
}

bool QpSolver::solve_presolved(const QpProblem& p, const QpSettings& s, int n_elim) noexcept {
  const int n = dims_.n;
  const int n_eq = dims_.n_eq;
  const int m = dims_.n_ineq;
  const int nk = n - n_elim;
  QpProblem& r = *reduced_;
  (void)r.resize({nk, n_eq - n_elim, m});
  const auto H = p.H();
  const auto A = p.A();
  auto Hr = r.H();
  auto gr = r.g();
  // Kept variables first (the eliminated ones a tail, as in the whole-body QP): block copies.
  const bool prefix = kept_[static_cast<std::size_t>(nk - 1)] == nk - 1;
  elim_prefix_ = prefix;
  if (prefix) {
    Hr = H.topLeftCorner(nk, nk);
    gr = p.g().head(nk);
    r.x_lower() = p.x_lower().head(nk);
    r.x_upper() = p.x_upper().head(nk);
    if (m > 0) r.C() = p.C().leftCols(nk);
  } else {
    for (int t = 0; t < nk; ++t) {
      const int j = kept_[static_cast<std::size_t>(t)];
      for (int k = 0; k < nk; ++k) Hr(k, t) = H(kept_[static_cast<std::size_t>(k)], j);
      gr(t) = p.g()(j);
      r.x_lower()(t) = p.x_lower()(j);
      r.x_upper()(t) = p.x_upper()(j);
    }
    if (m > 0) {
      auto Cr = r.C();
      for (int t = 0; t < nk; ++t) Cr.col(t) = p.C().col(kept_[static_cast<std::size_t>(t)]);
    }
  }
  if (m > 0) {
    r.l() = p.l();
    r.u() = p.u();
  }
  // x_j = β − cᵀx_K with c = a_{i,K}/α, β = b_i/α: ½h x_j² + g_j x_j adds h ccᵀ to H and
  // −(hβ + g_j) c to g (and a constant); c's nonzeros only (a contact row of the whole-body QP
  // touches one leg and the base: 12 of 30).
  int row = 0;
  int* nz_t = nz_index_.data();
  double* nz_c = nz_value_.data();
  for (int i = 0; i < n_eq; ++i) {
    const int j = row_var_[static_cast<std::size_t>(i)];
    if (j < 0) {
      auto ar = r.A().row(row);
      if (prefix) {
        ar = A.row(i).head(nk);
      } else {
        for (int t = 0; t < nk; ++t) ar(t) = A(i, kept_[static_cast<std::size_t>(t)]);
      }
      r.b()(row) = p.b()(i);
      ++row;
      continue;
    }
    const double alpha = A(i, j);
    const double h = H(j, j);
    const double gc = h * (p.b()(i) / alpha) + p.g()(j);
    int nnz = 0;
    for (int t = 0; t < nk; ++t) {
      const double a = A(i, prefix ? t : kept_[static_cast<std::size_t>(t)]);
      if (a == 0.0) continue;
      nz_t[nnz] = t;
      nz_c[nnz++] = a / alpha;
    }
    for (int a = 0; a < nnz; ++a) {
      const int ta = nz_t[a];
      gr(ta) -= gc * nz_c[a];
      if (h == 0.0) continue;
      const double hc = h * nz_c[a];
      double* col = &Hr.coeffRef(0, ta);  // column-major: column ta contiguous
      col[ta] += hc * nz_c[a];
      for (int b = a + 1; b < nnz; ++b) {
        const double v = hc * nz_c[b];
        col[nz_t[b]] += v;
        Hr.coeffRef(ta, nz_t[b]) += v;
      }
    }
  }
  if (!Hr.allFinite() || !gr.allFinite()) return false;

  // The inner warm start belongs to the last reduced problem: only while the pattern repeats.
  const bool same_pattern =
      warm_from_inner_ && last_elim_dims_ == dims_ &&
      std::equal(elim_row_.begin(), elim_row_.begin() + n, last_elim_row_.begin());
  if (!same_pattern) inner_->clear_warm_start();
  QpSettings si = s;
  si.presolve_singletons = false;
  const QpStatus st = inner_->solve(r, si);
  last_elim_dims_ = dims_;
  std::copy(elim_row_.begin(), elim_row_.begin() + n, last_elim_row_.begin());
  if (st != QpStatus::kOptimal) {
    warm_from_inner_ = false;
    return false;
  }

  // Back to the original problem: x_K, then x_j from its row; multipliers of the reduced
  // problem's active set, then each eliminated row's from x_j's stationarity h x_j + g_j = α y_i.
  const QpSolver& in = *inner_;
  auto x = x_.head(n);
  for (int j = 0; j < n; ++j) x(j) = 0.0;
  for (int t = 0; t < nk; ++t) x(kept_[static_cast<std::size_t>(t)]) = in.x_(t);
  q_ = 0;
  int kept_row = 0;
  for (int i = 0; i < n_eq; ++i) {
    if (row_var_[static_cast<std::size_t>(i)] < 0) row_var_[static_cast<std::size_t>(i)] = -1 - kept_row++;
  }
  // row_var_ now: ≥ 0 the eliminated variable, −1 − k the kept row k (decoded below).
  for (int k = 0; k < in.q_; ++k) {
    ActiveConstraint c = in.active_[static_cast<std::size_t>(k)];
    if (c.kind == ActiveKind::kEquality) {
      int i = 0;
      while (row_var_[static_cast<std::size_t>(i)] != -1 - c.index) ++i;
      c.index = i;
    } else if (c.kind == ActiveKind::kBoundLower || c.kind == ActiveKind::kBoundUpper) {
      c.index = kept_[static_cast<std::size_t>(c.index)];
    }
    active_[static_cast<std::size_t>(q_)] = c;
    u_(q_++) = in.u_(k);
  }
  n_eq_active_ = in.n_eq_active_;  // the reduced solve's equalities come first in its set
  save_active();  // inequalities and bounds in original indices (equalities are always re-added)
  for (int i = 0; i < n_eq; ++i) {
    int& j = row_var_[static_cast<std::size_t>(i)];
    if (j < 0) {
      j = -1;
      continue;
    }
    const double alpha = A(i, j);
    x(j) = (p.b()(i) - A.row(i).dot(x)) / alpha;  // x_j is still 0, no other eliminated in row i
    active_[static_cast<std::size_t>(q_)] = {ActiveKind::kEquality, i};
    u_(q_++) = (H(j, j) * x(j) + p.g()(j)) / alpha;
  }
  refine_presolved(p);
  const QpInfo& ii = in.info_;
  info_.iterations = ii.iterations;
  info_.warm_start_adds = ii.warm_start_adds;
  info_.proximal_iterations = ii.proximal_iterations;
  info_.working_set_solved = ii.working_set_solved;
  info_.redundant_equalities = ii.redundant_equalities;
  info_.regularized = ii.regularized;
  info_.previous_factor_used = ii.previous_factor_used;
  info_.refinement_steps = ii.refinement_steps;
  info_.working_set_factored = ii.working_set_factored;
  info_.rho = ii.rho;
  info_.eliminated = n_elim;
  finish(p);
  info_.status = QpStatus::kOptimal;
  // The outer factorisation and reference working set are not this problem's.
  factor_n_ = -1;
  ref_valid_ = false;
  h_definite_n_ = -1;
  last_solution_n_ = n;
  x_prev_.head(n) = x;
  warm_from_inner_ = true;
  return true;
}

void QpSolver::refine_presolved(const QpProblem& p) noexcept {
  // The reduced H carries h ccᵀ (h the eliminated variable's weight, e.g. the walk's slack weight
  // 1e5) on the kept variables (≈ 200 N): the reduced solve's rounding, ≈ eps·h·|x_K|, shows up in
  // the original problem's stationarity. Iterative refinement of the original KKT system on the
  // working set: its residual (r_s = H x + g − N u, r_p = b_W − N_Wᵀx) in the original
  // variables, where h multiplies only the small x_j, and the correction by the same block
  // elimination (x_j = β − cᵀx_K) with the inner solver's final factorisation (no new one):
  //   reduced r_K ← r_K − Σ_r c_r (h r_p,r / α_r + r_s,j),  (dx_K, du) from the reduced system,
  //   dx_j = r_p,r / α − cᵀdx_K,  dy_r = (h dx_j + r_s,j) / α.
  // x_j and y_r are refined as unknowns (recomputing them from their row and stationarity would
  // put x_j's rounding, times h, into the other rows' stationarity).
  constexpr int kMaxSteps = 1;  // one step reaches the full solve's level on the walking QPs
  constexpr double kTol = 1e-14;  // relative to 1 + ‖g‖∞ + ‖Hx‖∞ (1 + ‖b‖∞): rounding, stop
  const int n = dims_.n;
  const int n_eq = dims_.n_eq;
  QpSolver& in = *inner_;
  const int nk = in.dims_.n;
  const int qi = in.q_;
  const auto H = p.H();
  const auto A = p.A();
  const auto C = p.C();
  auto x = x_.head(n);
  auto res = res_s_.head(n);
  auto rs = jg_.head(nk);
  auto rp = res_p_.head(qi);
  auto dx = dx_.head(nk);
  auto du = du_.head(qi);
  auto re = v_.head(n_eq);  // r_p of the eliminated rows, by row
  const double g_norm = p.g().lpNorm<Eigen::Infinity>();
  const double b_norm = p.b().lpNorm<Eigen::Infinity>();
  for (int step = 0; step < kMaxSteps; ++step) {
    if (elim_prefix_) {  // H is block diagonal: H_KK and the eliminated variables' diagonal
      res.head(nk).noalias() = H.topLeftCorner(nk, nk) * x.head(nk);
      for (int j = nk; j < n; ++j) res(j) = H(j, j) * x(j);
    } else {
      res.noalias() = H * x;
    }
    const double hx_norm = res.lpNorm<Eigen::Infinity>();
    res += p.g();
    for (int k = 0; k < q_; ++k) {
      const ActiveConstraint c = active_[static_cast<std::size_t>(k)];
      const double uk = u_(k);
      switch (c.kind) {
        case ActiveKind::kEquality: res.noalias() -= uk * A.row(c.index).transpose(); break;
        case ActiveKind::kLower: res.noalias() -= uk * C.row(c.index).transpose(); break;
        case ActiveKind::kUpper: res.noalias() += uk * C.row(c.index).transpose(); break;
        case ActiveKind::kBoundLower: res(c.index) -= uk; break;
        case ActiveKind::kBoundUpper: res(c.index) += uk; break;
      }
    }
    double e_p = 0.0;
    for (int i = 0; i < n_eq; ++i) {
      if (row_var_[static_cast<std::size_t>(i)] < 0) continue;
      re(i) = p.b()(i) - A.row(i).dot(x);
      e_p = std::max(e_p, std::abs(re(i)));
    }
    for (int k = 0; k < qi; ++k) {
      rp(k) = -slack(p, active_[static_cast<std::size_t>(k)]);
      e_p = std::max(e_p, std::abs(rp(k)));
    }
    if (!(res.lpNorm<Eigen::Infinity>() > kTol * (1.0 + g_norm + hx_norm)) &&
        !(e_p > kTol * (1.0 + b_norm))) {
      return;
    }
    for (int t = 0; t < nk; ++t) rs(t) = res(kept_[static_cast<std::size_t>(t)]);
    for (int i = 0; i < n_eq; ++i) {
      const int j = row_var_[static_cast<std::size_t>(i)];
      if (j < 0) continue;
      const double alpha = A(i, j);
      const double f = (H(j, j) * re(i) / alpha + res(j)) / alpha;  // c_k = a_ik / α
      if (f == 0.0) continue;
      if (elim_prefix_) {
        rs.noalias() -= f * A.row(i).head(nk).transpose();
        continue;
      }
      for (int t = 0; t < nk; ++t) rs(t) -= f * A(i, kept_[static_cast<std::size_t>(t)]);
    }
    if (!in.solve_correction(rs, rp, dx, du)) return;
    for (int t = 0; t < nk; ++t) x(kept_[static_cast<std::size_t>(t)]) += dx(t);
    u_.head(qi) += du;
    int k = qi;
    for (int i = 0; i < n_eq; ++i) {
      const int j = row_var_[static_cast<std::size_t>(i)];
      if (j < 0) continue;
      const double alpha = A(i, j);
      double adx = 0.0;  // a_iK dx_K
      if (elim_prefix_) {
        adx = A.row(i).head(nk).dot(dx);
      } else {
        for (int t = 0; t < nk; ++t) adx += A(i, kept_[static_cast<std::size_t>(t)]) * dx(t);
      }
      const double dxj = (re(i) - adx) / alpha;
      x(j) += dxj;
      u_(k++) += (H(j, j) * dxj + res(j)) / alpha;
    }
    for (int a = 0; a < qi; ++a) {  // active bounds exactly on the bound
      const ActiveConstraint c = active_[static_cast<std::size_t>(a)];
      if (c.kind == ActiveKind::kBoundLower) x(c.index) = p.x_lower()(c.index);
      if (c.kind == ActiveKind::kBoundUpper) x(c.index) = p.x_upper()(c.index);
    }
  }
}

QpStatus QpSolver::solve(const QpProblem& p, const QpSettings& s) noexcept {
#ifdef EIGEN_RUNTIME_NO_MALLOC
  const NoMallocScope no_malloc;
#endif
  info_ = QpInfo{};
  info_.objective = std::numeric_limits<double>::quiet_NaN();  // until a solve ends optimal
  iterations_ = 0;
  final_factor_ = FinalFactor::kNone;
  // The previous solve's factorisation and working set, for a warm start on them.
  // With hessian_unchanged the warm path refines on J_; a reference without J (equalities first,
  // nothing violated) takes the full solve once, which forms J.
  const bool use_previous = ref_valid_ && s.warm_start && s.warm_refinement_steps > 0 &&
                            p.dims() == ref_dims_ && (ref_has_j_ || !s.hessian_unchanged);
  const bool h_was_definite = h_definite_n_ == p.dims().n;
  ref_valid_ = false;
  h_definite_n_ = -1;
  const QpStatus input = inner_mode_ ? QpStatus::kOptimal : check_input(p);
  if (input != QpStatus::kOptimal) {
    info_.status = input;
    return input;
  }
  const bool same_n = dims_.n == p.dims().n;
  dims_ = p.dims();
  const int n = dims_.n;
  const int m = dims_.n_ineq;
  q_ = 0;
  x_.head(n).setZero();

  // Trivially inconsistent bounds.
  for (int i = 0; i < m; ++i) {
    if (p.l()(i) > p.u()(i) || p.l()(i) == kInf || p.u()(i) == -kInf) {
      info_.status = QpStatus::kInfeasible;
      return info_.status;
    }
    row_norm_(i) = p.C().row(i).norm();
  }
  for (int j = 0; j < n; ++j) {
    if (p.x_lower()(j) > p.x_upper()(j) || p.x_lower()(j) == kInf || p.x_upper()(j) == -kInf) {
      info_.status = QpStatus::kInfeasible;
      return info_.status;
    }
  }

  // Singleton elimination (docs/qp.md): solve the smaller problem; the full one if that is not
  // optimal. The warm-start set must be the reduced solver's own (or empty).
  if (inner_ && s.presolve_singletons && !s.hessian_unchanged && dims_.n_eq > 0 &&
      (!s.warm_start || final_count_ == 0 || warm_from_inner_)) {
    const int n_elim = find_singletons(p);
    if (n_elim > 0 && solve_presolved(p, s, n_elim)) return QpStatus::kOptimal;
    info_ = QpInfo{};
    info_.objective = std::numeric_limits<double>::quiet_NaN();
    q_ = 0;
    x_.head(n).setZero();
  }
  warm_from_inner_ = false;
  load_sparse_rows(p);

  // Warm start on the previous working set with the previous factorisation (no update): H must
  // be positive definite (known when unchanged, else one Cholesky factorisation as the test).
  bool h_factored = false;  // U_ holds the Cholesky factor of this H (pd_tol of s)
  if (use_previous) {
    bool definite = s.hessian_unchanged && h_was_definite && ref_has_j_;
    if (!definite) {
      factor_pd_tol_ = s.pd_tol;
      definite = this->definite(p);
      h_factored = definite;
    }
    bool solved = false;
    if (definite && load_working_set(p, ref_q_)) {
      if (h_factored && s.warm_working_set_factor) {
        // H changed: refine on the last dual solve's factorisation while that keeps converging,
        // else (or when it does not converge) factor the working set's KKT system with the new
        // Cholesky factor.
        bool refined = false;
        if (refine_first_ && s.warm_refine_first && ref_has_j_) {
          refined = refine_on_previous_factor(p, s) && optimal_on_working_set(p, s);
          refine_first_ = refined;
        }
        if (refined) {
          solved = true;
          info_.previous_factor_used = true;
        } else {
          info_.refinement_steps = 0;
          solved = factor_working_set(s, p.g()) && optimal_on_working_set(p, s);
          info_.working_set_factored = solved;
        }
      } else {
        // H unchanged (or the direct solve disabled): refine on the previous factorisation.
        solved = ref_has_j_ && refine_on_previous_factor(p, s) && optimal_on_working_set(p, s);
        info_.previous_factor_used = solved;
      }
    }
    if (solved) {
      // J0 = U⁻¹ belongs to an older H when this one was factored (not inverted).
      if (h_factored) factor_n_ = -1;
      info_.factorization_reused = !h_factored;
      info_.rho = 0.0;
      info_.regularized = false;
      info_.iterations = 0;
      final_factor_ = info_.working_set_factored ? FinalFactor::kQr : FinalFactor::kJ;
      finish(p);
      info_.status = QpStatus::kOptimal;
      ref_valid_ = true;
      h_definite_n_ = n;
      last_solution_n_ = n;
      x_prev_.head(n) = x_.head(n);
      return QpStatus::kOptimal;
    }
    // Not optimal on the previous working set: the full warm-started solve below.
    info_.redundant_equalities = 0;
    q_ = 0;
    x_.head(n).setZero();
  }

  // Factorisation (reused when the caller says H is unchanged).
  QpStatus status = QpStatus::kOptimal;
  bool equalities_solved = false;  // solve_equalities_first() ran the solve
  j_formed_ = true;
  if (s.hessian_unchanged && factor_n_ == n) {
    info_.factorization_reused = true;
  } else {
    factor_pd_tol_ = s.pd_tol;
    factor_n_ = -1;
    double rho = 0.0;
    Factor f = Factor::kPositiveDefinite;
    // Equalities first (docs/qp.md): definite H, equality rows, nothing to warm start from (a
    // caller that keeps H constant gets J formed by the dual method, for its refinement path).
    const bool equalities_first = s.equalities_first && dims_.n_eq > 0 && dims_.n_eq <= n &&
                                  !s.hessian_unchanged &&
                                  (!s.warm_start || final_count_ == 0);
    bool singular = false;
    if (equalities_first && !h_factored) {
      h_factored = this->definite(p);
      singular = !h_factored;
    }
    if (equalities_first && h_factored) {
      factor_rho_ = 0.0;
      equalities_solved = solve_equalities_first(p, s, status);
      if (equalities_solved && status == QpStatus::kNumericalFailure) {
        info_.status = status;
        return status;
      }
    }
    if (equalities_solved) {
      // J0_ is formed (factor_n_ = n) only when the main loop ran; rho = 0.
    } else if (h_factored) {
      factor_to_upper();
    } else if (singular) {
      f = Factor::kSingular;
    } else {
      f = cholesky(p, 0.0);
    }
    if (f == Factor::kSingular) {
      double max_diag = 1.0;
      for (int i = 0; i < n; ++i) max_diag = std::max(max_diag, std::abs(p.H()(i, i)));
      rho = s.proximal_rho * max_diag;
      f = cholesky(p, rho);
      // Tiny negative eigenvalues (rounding in the data of a semidefinite H) count as zero.
      const double tolerated = s.negative_eigenvalue_tol * max_diag;
      if (f == Factor::kIndefinite && tolerated > rho) {
        rho = tolerated;
        f = cholesky(p, rho);
      }
    }
    if (f != Factor::kPositiveDefinite) {
      info_.status = QpStatus::kNonConvex;
      return info_.status;
    }
    if (!equalities_solved) {
      invert_factor();
      if (!J0_.topLeftCorner(n, n).allFinite()) {
        info_.status = QpStatus::kNumericalFailure;
        return info_.status;
      }
      factor_n_ = n;
      factor_rho_ = rho;
    }
  }
  info_.rho = factor_rho_;
  info_.regularized = factor_rho_ > 0.0;
  if (factor_rho_ == 0.0) h_definite_n_ = n;

  if (equalities_solved) {
    // solved (status set) by solve_equalities_first()
  } else if (factor_rho_ == 0.0) {
    status = run_dual(p, s, s.warm_start, p.g());
  } else {
    // Proximal point on the semidefinite problem: x_k+1 = argmin f(x) + ρ/2‖x − x_k‖² (exact limit).
    const double rho = factor_rho_;
    auto x_prev = x_prev_.head(n);
    // The prox centre starts at the previous solution (kept in x_prev_) when warm starting.
    if (!(s.warm_start && same_n && last_solution_n_ == n)) x_prev.setZero();
    const double g_scale = 1.0 + p.g().lpNorm<Eigen::Infinity>();
    status = QpStatus::kIterationLimit;
    prox_count_ = -1;
    for (int k = 0; k < s.max_proximal_iterations; ++k) {
      g_eff_.head(n) = p.g() - rho * x_prev;
      ++info_.proximal_iterations;
      // From the second step on, the dual method resumes on the last step's factorisation.
      const QpStatus inner = run_dual(p, s, k > 0 || s.warm_start, g_eff_.head(n),
                                      k > 0 && s.proximal_resume);
      if (inner != QpStatus::kOptimal) {
        status = inner;
        break;
      }
      const double step = n > 0 ? (x_.head(n) - x_prev).lpNorm<Eigen::Infinity>() : 0.0;
      x_prev = x_.head(n);
      if (rho * step <= s.proximal_tol * g_scale) {
        status = QpStatus::kOptimal;
        break;
      }
      // The working set repeats: solve the unregularised problem on it exactly (the proximal
      // iterations alone converge only linearly, slowly along directions of small curvature).
      if (same_working_set()) {
        if (solve_working_set(p, s)) {
          info_.working_set_solved = true;
          status = QpStatus::kOptimal;
          break;
        }
        x_.head(n) = x_prev;
      }
      prox_count_ = q_;
      std::copy(active_.begin(), active_.begin() + q_, prox_active_.begin());
    }
  }
  info_.iterations = iterations_;
  finish(p);
  if (status != QpStatus::kOptimal) info_.objective = std::numeric_limits<double>::quiet_NaN();
  info_.status = status;
  if (status == QpStatus::kOptimal) {
    last_solution_n_ = n;
    x_prev_.head(n) = x_.head(n);
    if (factor_rho_ == 0.0) {
      final_factor_ = j_formed_ ? FinalFactor::kJ : FinalFactor::kQr;
      // J_, R_ and the working set stay for the next warm start (solve_on_previous_factor).
      ref_valid_ = true;
      ref_has_j_ = j_formed_;
      refine_first_ = true;
      ref_dims_ = dims_;
      ref_q_ = q_;
    }
  } else {
    last_solution_n_ = -1;
  }
  return status;
}

}  // namespace comand::control::qp
