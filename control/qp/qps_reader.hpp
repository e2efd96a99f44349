#pragma once
// Reader for quadratic programs in free MPS format with a quadratic objective section ("QPS", as in
// the Maros–Meszaros convex QP test set). Loading code: not real-time, throws QpsError with
// "<file>:<line>: <what was wrong>".
//
// Sections: NAME, OBJSENSE (MIN/MAX), ROWS (N/E/L/G), COLUMNS (MARKER lines ignored), RHS, RANGES,
// BOUNDS (UP LO FX FR MI PL BV LI UI), QUADOBJ (lower triangle, mirrored) or QMATRIX (full,
// must be symmetric), ENDATA. The objective is ½ xᵀQx + cᵀx + c0 with c0 = −(RHS of the
// objective row). The first N row is the objective; further N rows are free rows and ignored.
// Variables default to 0 ≤ x < +inf; values with |v| ≥ 1e30 mean infinity; "UP" with a negative
// value on a variable whose lower bound is still the default 0 sets the lower bound to −inf
// (the classic MPS rule). Integrality (BV, LI, UI, MARKER) is ignored: the continuous relaxation.

#include <Eigen/Core>

#include <filesystem>
#include <istream>
#include <stdexcept>
#include <string>
#include <vector>

#include "control/qp/qp_problem.hpp"

namespace comand::control::qp {

class QpsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct QpsEntry {
  int row = 0;
  int col = 0;
  double value = 0.0;
};

// The problem as read, with sparse matrices (both triangles of Q stored).
struct QpsModel {
  std::string name;
  std::string objective_row;
  bool maximize = false;
  std::vector<std::string> column_names;
  std::vector<std::string> row_names;  // constraint rows in file order (objective and free rows excluded)
  std::vector<char> row_types;         // 'E', 'L' or 'G'
  std::vector<double> row_lower;       // from RHS and RANGES
  std::vector<double> row_upper;
  std::vector<QpsEntry> constraint_entries;  // (row index, column index, value)
  std::vector<QpsEntry> hessian_entries;     // symmetric, both triangles
  std::vector<double> objective;             // c
  double objective_constant = 0.0;           // c0
  std::vector<double> column_lower;
  std::vector<double> column_upper;

  [[nodiscard]] int num_columns() const noexcept { return static_cast<int>(column_names.size()); }
  [[nodiscard]] int num_rows() const noexcept { return static_cast<int>(row_names.size()); }
};

// Parses QPS text; `source` names the input in error messages.
[[nodiscard]] QpsModel parse_qps(std::istream& in, const std::string& source);
// Opens and parses a file (error if it cannot be opened).
[[nodiscard]] QpsModel read_qps(const std::filesystem::path& file);

// Dense problem for QpSolver: rows with equal finite lower and upper bound become A x = b, the other
// rows l ≤ C x ≤ u (file order kept within each group), column bounds become variable bounds.
// A maximisation problem is negated (minimise −f). Throws QpsError if the model has more than
// `max_variables` columns (the solver is dense).
struct DenseQp {
  QpProblem problem{QpDimensions{}};
  double objective_constant = 0.0;  // add to ½xᵀHx + gᵀx (already negated for MAX)
  bool negated = false;             // objective of the file = −(QP objective) when true
  std::vector<int> eq_rows;         // model row of each A row
  std::vector<int> ineq_rows;       // model row of each C row
};
[[nodiscard]] DenseQp to_dense_qp(const QpsModel& model, int max_variables = 5000);

// Writes `problem` (its actual size) as free MPS + QUADOBJ that read_qps/to_dense_qp read back to
// the same QpProblem: columns x0.., equality rows e0.. (E), inequality rows c0.. (L, G, or G with a
// range for two-sided rows; l = u rows are written as E and come back as equalities), non-zero
// entries only, numbers with 17 significant digits (a range is u − l, so the far side of a
// two-sided row may come back 1 ulp off). Rows without any finite bound are left out. Not
// real-time. Throws std::runtime_error when the stream fails.
void write_qps(const QpProblem& problem, const std::string& name, std::ostream& out);

}  // namespace comand::control::qp
