#pragma once
// Dense convex QP solver: Goldfarb–Idnani dual active-set method (Goldfarb & Idnani, Math. Prog. 27,
// 1983) on the problem stored in a QpProblem (see qp_problem.hpp), with
//  - two-sided inequality rows (at most one side active) and cheap variable-bound constraints,
//  - warm start from the previous (or a caller-given) active set,
//  - reuse of the Hessian factorisation when H is unchanged (e.g. the footstep MPC),
//  - positive semidefinite H by proximal-point iterations on H + ρI (exact solution of the
//    unregularised problem; docs/qp.md),
//  - rank-revealing handling of dependent equality rows (consistent rows dropped, else infeasible).
// The constructor allocates everything; solve() is noexcept and allocation-free.

#include <Eigen/Core>

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "control/qp/qp_problem.hpp"

namespace comand::control::qp {

enum class QpStatus : std::uint8_t {
  kOptimal,           // KKT point found (residuals in QpInfo::kkt)
  kInfeasible,        // constraints inconsistent (incl. inconsistent dependent equalities, l > u)
  kIterationLimit,    // active-set or proximal iteration cap reached (also: unbounded PSD problems)
  kNumericalFailure,  // factorisation or step breakdown (non-finite intermediate values)
  kNonConvex,         // H is not positive semidefinite
  kInvalidInput,      // NaN/inf in H, g, A, b, C or NaN in bounds, or sizes above the maximum
};

[[nodiscard]] const char* to_string(QpStatus status) noexcept;

struct QpSettings {
  // Cap on active-set changes (adds + drops) per solve, proximal runs included; 0 selects
  // 10·(2n + n_eq + n_ineq) + 100. A solve that reaches it returns kIterationLimit (never
  // kOptimal), so a real-time caller can bound the work per control cycle (docs/qp.md).
  int max_iterations = 0;
  // A constraint side counts as violated when its slack < -feasibility_tol·(1 + |bound|).
  double feasibility_tol = 1e-10;
  // A new constraint normal is treated as linearly dependent on the active ones when the part of
  // J'n outside the active range is ≤ dependency_tol·‖J'n‖ (J = L⁻ᵀQ, H-metric angle).
  double dependency_tol = 1e-10;
  // H counts as singular (semidefinite) when a Cholesky pivot ≤ pd_tol·max H_ii: definite H with a
  // condition number up to ~1/pd_tol is solved directly.
  double pd_tol = 1e-12;
  // Proximal weight for semidefinite H: ρ = proximal_rho·max(1, max H_ii).
  double proximal_rho = 1e-6;
  // Eigenvalues of H down to −negative_eigenvalue_tol·max(1, max H_ii) count as zero (rounding in
  // the data of a semidefinite H): such an H is solved like a semidefinite one, with ρ at least
  // that large. A more negative eigenvalue gives kNonConvex.
  double negative_eigenvalue_tol = 1e-4;
  // Proximal iterations stop when the stationarity residual of the unregularised problem,
  // ρ‖x_k+1 − x_k‖∞, is ≤ proximal_tol·(1 + ‖g‖∞), or earlier when the exact solve on the working
  // set of the last proximal step passes the KKT test (docs/qp.md).
  double proximal_tol = 1e-12;
  int max_proximal_iterations = 200;
  // Each proximal step after the first resumes the dual method on the factorisation and working
  // set the previous step ended with (only the linear term changes between steps), instead of
  // re-adding that working set to a fresh factorisation (q updates of O(n²) each).
  bool proximal_resume = true;
  // Start from the active set of the previous solve (or of set_warm_start()).
  bool warm_start = false;
  // Warm start on the previous solve's own working set (definite H, same sizes): first try to
  // solve the new problem on that working set without the dual method — factored directly when H
  // changed (warm_working_set_factor), else by at most this many steps of iterative refinement on
  // the previous solve's factorisation (each O(n²)); accepted only if the result passes the
  // optimality test, else the solver refactors and runs the warm-started dual active-set method
  // (docs/qp.md, "Warm start on the previous working set"). 0 disables both.
  int warm_refinement_steps = 6;
  // Warm start on the previous solve's own working set when H changed (not hessian_unchanged):
  // solve the KKT system of that working set directly (H = UᵀU, the Cholesky factor of the
  // definiteness test, and a Householder QR of U⁻ᵀN: no J = L⁻ᵀQ, no main loop); accepted only
  // if the result passes the same optimality test (docs/qp.md). Needs warm_refinement_steps > 0.

  bool warm_working_set_factor = true;
  // With warm_working_set_factor and a changed H: first refine on the factorisation of the last
  // dual solve (at most warm_refinement_steps steps, each O(n²), cheaper than the direct solve when
  // the data changed little since that solve), with the direct solve as the fallback. After a
  // refinement that does not converge the direct solve comes first until the next dual solve
  // (QpInfo::previous_factor_used / working_set_factored tell which path was taken).
  bool warm_refine_first = true;
  // H is bit-identical to the previous solve with the same n: reuse its factorisation.
  bool hessian_unchanged = false;
  // Definite H, equality rows, no warm-start set: solve the equality-constrained problem first by
  // a direct factorisation of its KKT system (H = LLᵀ, Householder QR of L⁻¹Aᵀ; no J = L⁻ᵀQ, no
  // n_eq updates of J), and form J only if an inequality or bound is violated at that solution
  // (docs/qp.md, "Equalities first"). Off: the equalities are added to J = L⁻ᵀ one at a time.
  bool equalities_first = true;
  // Singleton elimination (docs/qp.md, "Singleton elimination"): a variable that appears in
  // exactly one equality row (with a coefficient ≥ 1e-3 of that row's largest), in no inequality
  // row, has no finite bound and no off-diagonal entry in H (H_jj ≥ 0) is eliminated with its row
  // (x_j = (b_r − Σ a_rk x_k)/a_rj, its cost folded into H and g of the others), and the smaller
  // problem is solved instead; x_j and the row's multiplier follow from it, the KKT report is of
  // the original problem. On the whole-body QP of a walk the stance slacks and the CoM slack go
  // (45 / 21 → 30 / 6 in double support). Not used with hessian_unchanged (the folded H changes
  // with A) or a warm-start set given by set_warm_start(); a reduced solve that is not optimal
  // falls back to the full problem, so every status other than kOptimal is the full solve's.
  // The result is refined once on the original KKT system (the folded 1e5 slack weight of the walk
  // would otherwise leave ~1e-6 in its stationarity): KKT ~1e-12 on the walking QPs. Off by
  // default: warm-started (the controller's mode) it costs as much as the full warm solve
  // (docs/performance.md, ninth session); cold it saves ~20 %.
  bool presolve_singletons = false;
};

// One active constraint: an equality row, a side of an inequality row, or a side of a bound.
enum class ActiveKind : std::uint8_t { kEquality, kLower, kUpper, kBoundLower, kBoundUpper };
struct ActiveConstraint {
  ActiveKind kind = ActiveKind::kEquality;
  int index = 0;  // row of A or C, or variable index for bounds

  friend bool operator==(const ActiveConstraint&, const ActiveConstraint&) = default;
};

// Infinity norms of the KKT conditions of the original (unregularised) problem at (x, y, z, w),
// with the Lagrangian convention H x + g = Aᵀy + Cᵀz + w:
struct KktResiduals {
  double stationarity = 0.0;     // ‖H x + g − Aᵀy − Cᵀz − w‖∞
  double primal_eq = 0.0;        // ‖A x − b‖∞ (redundant rows included)
  double primal_ineq = 0.0;      // max violation of l ≤ C x ≤ u and x_lower ≤ x ≤ x_upper
  double dual = 0.0;             // max wrong-sign part: z_i, w_i ≥ 0 at lower, ≤ 0 at upper, 0 free
  double complementarity = 0.0;  // max |z_i|·(distance of C x to the bound z_i's sign refers to)

  [[nodiscard]] double max() const noexcept;
};

struct QpInfo {
  QpStatus status = QpStatus::kInvalidInput;
  int iterations = 0;           // active-set changes (adds + drops) in the main loop, all runs
  int warm_start_adds = 0;      // constraints taken from the warm-start set
  int proximal_iterations = 0;  // 0 when H is positive definite
  bool working_set_solved = false;  // semidefinite H: ended by the exact working-set solve
  int active_count = 0;         // active constraints at the end (equalities included)
  int redundant_equalities = 0; // consistent dependent equality rows dropped
  bool regularized = false;     // H was singular: proximal iterations on H + ρI
  bool factorization_reused = false;  // the Cholesky factorisation of H was skipped
  // Solved on the previous working set with the previous solve's factorisation (warm start; no
  // factorisation update), with refinement_steps steps of iterative refinement.
  bool previous_factor_used = false;
  int refinement_steps = 0;
  // Solved on the previous working set with a fresh factorisation of its KKT system (Cholesky of
  // H, QR of the normals in the H metric) instead of the dual method: warm start, H changed.
  bool working_set_factored = false;
  double rho = 0.0;
  int eliminated = 0;           // variables (and equality rows) removed by singleton elimination
  double objective = 0.0;       // ½ xᵀHx + gᵀx of the original problem when optimal, else NaN
  KktResiduals kkt;
};

class QpSolver {
 public:
  // Allocates the workspace for problems up to `max`. Throws std::invalid_argument on negative sizes.
  explicit QpSolver(QpDimensions max);

  // Solves `problem` (any size ≤ max). noexcept, allocation-free, bounded by iteration caps.
  [[nodiscard]] QpStatus solve(const QpProblem& problem, const QpSettings& settings) noexcept;

  [[nodiscard]] const QpInfo& info() const noexcept { return info_; }
  // Primal solution and signed multipliers of the last solve (sizes of that problem).
  [[nodiscard]] auto x() const noexcept { return x_.head(dims_.n); }
  [[nodiscard]] auto y() const noexcept { return y_.head(dims_.n_eq); }
  [[nodiscard]] auto z() const noexcept { return z_.head(dims_.n_ineq); }
  [[nodiscard]] auto w() const noexcept { return w_.head(dims_.n); }
  // Active set at the end of the last solve; used by the next warm start.
  [[nodiscard]] std::span<const ActiveConstraint> active_set() const noexcept {
    return {final_active_.data(), static_cast<std::size_t>(final_count_)};
  }
  // Replaces the warm-start set (e.g. saved per support phase). Entries out of range for the next
  // problem are ignored then. Returns false if more than n_max entries. Real-time safe.
  [[nodiscard]] bool set_warm_start(std::span<const ActiveConstraint> set) noexcept;
  void clear_warm_start() noexcept {
    final_count_ = 0;
    ref_valid_ = false;
    warm_from_inner_ = false;
    if (inner_) inner_->clear_warm_start();
  }
  // Forces a refactorisation at the next solve.
  void invalidate_factorization() noexcept {
    factor_n_ = -1;
    ref_valid_ = false;
    if (inner_) inner_->invalidate_factorization();
  }

 private:
  enum class Factor : std::uint8_t { kPositiveDefinite, kSingular, kIndefinite };

  // inner: the solver of the reduced problem (no elimination of its own, no input check, no KKT
  // report: the outer solver does those on the original problem).
  QpSolver(QpDimensions max, bool inner);
  // Singleton elimination: marks the eliminable variables of `p` (elim_row_, row_var_, kept_);
  // returns how many.
  [[nodiscard]] int find_singletons(const QpProblem& p) noexcept;
  // Builds the reduced problem, solves it with inner_ and maps the result back (x_, active_, u_,
  // info_, KKT report of p); false if the reduced solve is not optimal (nothing of the outer
  // solver's factorisation touched).
  [[nodiscard]] bool solve_presolved(const QpProblem& p, const QpSettings& s, int n_elim) noexcept;

  // Iterative refinement of a reduced solve (singleton elimination): the outer solver's residual
  // of the original problem, in this (inner) solver's variables and working-set order, solved
  // with the factorisation this solver ended with (no new factorisation); false if there is none
  // (proximal iterations) or the result is not finite.
  [[nodiscard]] bool solve_correction(Eigen::Ref<const Eigen::VectorXd> rs,
                                      Eigen::Ref<const Eigen::VectorXd> rp,
                                      Eigen::Ref<Eigen::VectorXd> dx,
                                      Eigen::Ref<Eigen::VectorXd> du) noexcept;
  // solve_factored() for the factorisation of factor_working_set() (L, QR of L⁻¹N).
  void solve_qr(Eigen::Ref<const Eigen::VectorXd> gv, Eigen::Ref<const Eigen::VectorXd> bv,
                Eigen::Ref<Eigen::VectorXd> xo, Eigen::Ref<Eigen::VectorXd> uo) noexcept;
  // Refines the mapped-back solution of solve_presolved() on the original problem.
  void refine_presolved(const QpProblem& p) noexcept;

  [[nodiscard]] QpStatus check_input(const QpProblem& p) const noexcept;
  [[nodiscard]] Factor cholesky(const QpProblem& p, double shift) noexcept;
  // H positive definite by the pivot test of cholesky(p, 0); leaves H = LLᵀ in U_'s lower part.
  [[nodiscard]] bool definite(const QpProblem& p) noexcept;
  // H + shift·I = LLᵀ (right-looking) into U_'s lower triangle; false at a pivot ≤ pd_tol·max H_ii.
  [[nodiscard]] bool lower_cholesky(const QpProblem& p, double shift) noexcept;
  // Turns definite()'s L into the U = Lᵀ of cholesky() (upper part, zeros below).
  void factor_to_upper() noexcept;
  void invert_factor() noexcept;
  // resume: start on J_, R_ and the working set left by the last run for the same H + ρI and
  // constraints (next proximal step), instead of J = J0 and q factor updates.
  [[nodiscard]] QpStatus run_dual(const QpProblem& p, const QpSettings& s, bool warm,
                                  Eigen::Ref<const Eigen::VectorXd> g, bool resume = false) noexcept;
  // From a factored working set with (x, u) for g: drop negative multipliers, then the
  // Goldfarb–Idnani main loop.
  [[nodiscard]] QpStatus run_main_loop(const QpProblem& p, Eigen::Ref<const Eigen::VectorXd> g,
                                       int max_iter, double dep_tol, double feas_tol) noexcept;
  void reset_active() noexcept;
  void compute_d(const QpProblem& p, ActiveConstraint c) noexcept;
  // d_ = Jᵀa for a sparse row a (n values); false (d_ untouched) if a is too dense for it.
  [[nodiscard]] bool sparse_row_product(const double* row) noexcept;
  [[nodiscard]] double slack(const QpProblem& p, ActiveConstraint c) const noexcept;
  [[nodiscard]] double rhs(const QpProblem& p, ActiveConstraint c) const noexcept;
  // Step directions for a constraint whose J'n is in d_: z_ = J2 d2, r_ = R⁻¹ d1; returns ‖d2‖.
  [[nodiscard]] double directions() noexcept;
  // z_ready: zdir_ holds J2 d2 for this d_ and J_ (from directions()), which saves a product.
  void add_to_factor(ActiveConstraint c, double multiplier, bool z_ready = false) noexcept;
  void drop_from_factor(int k) noexcept;
  void mark(ActiveConstraint c, std::int8_t state) noexcept;
  void save_active() noexcept;
  [[nodiscard]] bool recompute_primal_dual(Eigen::Ref<const Eigen::VectorXd> g) noexcept;
  void load_sparse_rows(const QpProblem& p) noexcept;
  [[nodiscard]] bool find_violated(const QpProblem& p, double tol, ActiveConstraint& out) noexcept;
  // Semidefinite H: exact minimiser of the unregularised problem on the current working set
  // (reduced Hessian J2ᵀHJ2 = I − ρJ2ᵀJ2); true if it is a KKT point of the whole problem.
  [[nodiscard]] bool solve_working_set(const QpProblem& p, const QpSettings& s) noexcept;
  [[nodiscard]] bool same_working_set() const noexcept;
  // Warm start on the previous working set with the previous factorisation (J_, R_ kept from the
  // last solve) and iterative refinement; true if the result is optimal for `p`.
  // Loads the previous working set's rows of `p` (Nt_, rhs_cache_); false if a side became infinite.
  [[nodiscard]] bool load_working_set(const QpProblem& p, int q) noexcept;
  // Cold start with equalities only (H = LLᵀ in U_'s lower triangle): the equality-constrained
  // solution by factor_working_set(); if it violates nothing it is the optimum (J_ not formed),
  // else J = L⁻ᵀQ and R are formed from the QR and the main loop runs. false (nothing changed
  // but the scratch) if the equality rows are dependent: the dual method handles them then.
  [[nodiscard]] bool solve_equalities_first(const QpProblem& p, const QpSettings& s,
                                            QpStatus& status) noexcept;
  [[nodiscard]] bool refine_on_previous_factor(const QpProblem& p, const QpSettings& s) noexcept;
  // Warm start on the previous working set with a fresh factorisation of its KKT system: H = LLᵀ
  // (from definite()) and a Householder QR of L⁻¹N; false if the set is not regular.
  [[nodiscard]] bool factor_working_set(const QpSettings& s,
                                        Eigen::Ref<const Eigen::VectorXd> g) noexcept;
  // (x_, u_) on the working set is optimal for `p` (multiplier signs, feasibility, dependent rows).
  [[nodiscard]] bool optimal_on_working_set(const QpProblem& p, const QpSettings& s) noexcept;
  // (x, u) with H_f x + gv = N_f u, N_fᵀ x = bv for the factored H_f, N_f (J_, R_, q_ columns).
  void solve_factored(Eigen::Ref<const Eigen::VectorXd> gv, Eigen::Ref<const Eigen::VectorXd> bv,
                      Eigen::Ref<Eigen::VectorXd> xo, Eigen::Ref<Eigen::VectorXd> uo) noexcept;
  void finish(const QpProblem& p) noexcept;

  QpDimensions max_;
  QpDimensions dims_;
  QpInfo info_;

  // Factorisation: H + ρI = UᵀU (U = Lᵀ upper), J0 = U⁻¹ = L⁻ᵀ; J = L⁻ᵀQ and R with L⁻¹N = Q[R; 0]
  // (N: active constraint normals as columns).
  Eigen::MatrixXd U_;
  Eigen::MatrixXd J0_;
  Eigen::MatrixXd J_;
  Eigen::MatrixXd R_;
  Eigen::MatrixXd B_;  // reduced Hessian of the working-set solve (semidefinite H)
  // Active constraint normals of the current problem as rows (warm start on the previous factor).
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> Nt_;
  int factor_n_ = -1;
  double factor_rho_ = 0.0;
  double factor_pd_tol_ = 1e-12;

  Eigen::VectorXd x_, y_, z_, w_;
  Eigen::VectorXd d_, zdir_, r_, u_, work_, g_eff_, x_prev_, cx_, row_norm_, rhs_cache_;
  Eigen::VectorXd res_s_, res_p_, dx_, du_, jg_, v_;
  Eigen::VectorXd nz_value_;  // nonzeros of one constraint row (sparse_row_product)
  std::vector<int> nz_index_;
  std::vector<int> l_bottom_;  // last row that can be nonzero in column k of L (lower_cholesky)
  // C in compressed rows (load_sparse_rows(); capacity n_ineq_max · n_max / 4, empty if n_max < 64).
  std::vector<int> c_ptr_, c_col_;
  std::vector<double> c_val_;
  bool c_sparse_ = false;
  std::vector<ActiveConstraint> active_;        // size n_max; first q_ entries used
  std::vector<ActiveConstraint> final_active_;  // warm-start set
  std::vector<ActiveConstraint> prox_active_;   // working set of the previous proximal step
  std::vector<std::int8_t> ineq_state_;  // 0 inactive, +1 lower active, -1 upper active
  std::vector<std::int8_t> bound_state_;
  std::vector<std::int8_t> eq_redundant_;
  int q_ = 0;
  int n_eq_active_ = 0;
  int final_count_ = 0;
  int iterations_ = 0;
  int last_solution_n_ = -1;
  int prox_count_ = -1;
  // J_, R_, active_[0, ref_q_), n_eq_active_, eq_redundant_ and the states are the factorisation
  // and working set of the last solve (optimal, definite H, sizes ref_dims_).
  bool ref_valid_ = false;
  QpDimensions ref_dims_{};
  int ref_q_ = 0;
  int h_definite_n_ = -1;  // the last solve's H (size n) was positive definite
  // J_, R_ belong to the reference working set (false after a solve that never formed J, e.g.
  // equalities first with nothing violated): the refinement paths need them.
  bool ref_has_j_ = false;
  bool j_formed_ = true;  // the current solve formed J_ (cleared by solve_equalities_first)
  // Warm start with a changed H: refine on the factorisation of the last dual solve first (cheap
  // while that factorisation is close to the new problem), set after a dual solve or a converged
  // refinement; cleared when a refinement does not converge, so the working set is then factored
  // directly until the next dual solve refreshes the factorisation.
  bool refine_first_ = true;

  // Singleton elimination (presolve_singletons): the reduced problem and its solver (allocated
  // when n_eq_max > 0), per variable the equality row that eliminates it (−1: kept), per equality
  // row the variable it eliminates (−1: kept row), the kept variables in order, and the pattern of
  // the last reduced solve (its warm start is the inner solver's only while the pattern repeats).
  std::unique_ptr<QpSolver> inner_;
  std::unique_ptr<QpProblem> reduced_;
  std::vector<int> elim_row_, row_var_, kept_, col_count_, last_elim_row_;
  QpDimensions last_elim_dims_{-1, -1, -1};
  bool inner_mode_ = false;
  // The factorisation of the last optimal solve's working set: J_ and R_ (dual method, or the
  // previous solve's in a refined warm start), the direct working-set factorisation, or none.
  enum class FinalFactor : std::uint8_t { kNone, kJ, kQr };
  FinalFactor final_factor_ = FinalFactor::kNone;
  bool warm_from_inner_ = false;  // final_active_ is the last reduced solve's set, mapped back
  bool elim_prefix_ = false;      // the kept variables of the last reduced solve are a prefix
};

}  // namespace comand::control::qp
