#include "control/qp/qps_reader.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <unordered_map>
#include <unordered_set>
#include <utility>

namespace comand::control::qp {

namespace {

enum class Section { kNone, kName, kObjSense, kRows, kColumns, kRhs, kRanges, kBounds, kQuadObj, kQMatrix, kEnd };

std::string upper(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char ch) { return static_cast<char>(std::toupper(ch)); });
  return s;
}

std::vector<std::string> tokens_of(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream ss(line);
  std::string t;
  while (ss >> t) out.push_back(t);
  return out;
}

class Parser {
 public:
  Parser(std::istream& in, std::string source) : in_(in), source_(std::move(source)) {}

  QpsModel run() {
    std::string line;
    while (std::getline(in_, line)) {
      ++line_no_;
      if (!line.empty() && line.back() == '\r') line.pop_back();
      const auto first = line.find_first_not_of(" \t");
      if (first == std::string::npos || line[first] == '*') continue;
      const std::vector<std::string> t = tokens_of(line);
      if (first == 0) {
        header(t);
        if (section_ == Section::kEnd) break;
        continue;
      }
      data(t);
    }
    if (section_ != Section::kEnd) fail("missing ENDATA");
    if (model_.objective_row.empty()) fail("no objective row (ROWS section needs an N row)");
    finish();
    return std::move(model_);
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw QpsError(source_ + ":" + std::to_string(line_no_) + ": " + what);
  }

  double number(const std::string& tok, const char* what) const {
    const std::string u = upper(tok);
    if (u == "INF" || u == "+INF" || u == "INFINITY" || u == "+INFINITY") return kInf;
    if (u == "-INF" || u == "-INFINITY") return -kInf;
    errno = 0;
    char* end = nullptr;
    const double v = std::strtod(tok.c_str(), &end);
    if (end == tok.c_str() || *end != '\0' || errno == ERANGE || std::isnan(v)) {
      fail(std::string("expected a number for ") + what + ", got '" + tok + "'");
    }
    if (v >= 1e30) return kInf;
    if (v <= -1e30) return -kInf;
    return v;
  }

  void header(const std::vector<std::string>& t) {
    const std::string key = upper(t[0]);
    auto expect_order = [&](Section at_least_after) {
      if (section_ < at_least_after) fail("section " + key + " out of order");
    };
    if (key == "NAME") {
      if (section_ != Section::kNone) fail("NAME must be the first section");
      section_ = Section::kName;
      if (t.size() > 1) model_.name = t[1];
    } else if (key == "OBJSENSE") {
      section_ = Section::kObjSense;
      if (t.size() > 1) sense(t[1]);
    } else if (key == "ROWS") {
      if (saw_rows_) fail("duplicate ROWS section");
      saw_rows_ = true;
      section_ = Section::kRows;
    } else if (key == "COLUMNS") {
      if (!saw_rows_) fail("COLUMNS before ROWS");
      section_ = Section::kColumns;
    } else if (key == "RHS") {
      expect_order(Section::kColumns);
      section_ = Section::kRhs;
    } else if (key == "RANGES") {
      expect_order(Section::kColumns);
      section_ = Section::kRanges;
    } else if (key == "BOUNDS") {
      expect_order(Section::kColumns);
      section_ = Section::kBounds;
    } else if (key == "QUADOBJ") {
      expect_order(Section::kColumns);
      if (quad_kind_ == Section::kQMatrix) fail("both QUADOBJ and QMATRIX given");
      quad_kind_ = Section::kQuadObj;
      section_ = Section::kQuadObj;
    } else if (key == "QMATRIX") {
      expect_order(Section::kColumns);
      if (quad_kind_ == Section::kQuadObj) fail("both QUADOBJ and QMATRIX given");
      quad_kind_ = Section::kQMatrix;
      section_ = Section::kQMatrix;
    } else if (key == "ENDATA") {
      section_ = Section::kEnd;
    } else {
      fail("unknown or unsupported section '" + t[0] +
           "' (supported: NAME OBJSENSE ROWS COLUMNS RHS RANGES BOUNDS QUADOBJ QMATRIX ENDATA)");
    }
  }

  void sense(const std::string& tok) {
    const std::string u = upper(tok);
    if (u == "MAX" || u == "MAXIMIZE") {
      model_.maximize = true;
    } else if (u == "MIN" || u == "MINIMIZE") {
      model_.maximize = false;
    } else {
      fail("OBJSENSE must be MIN or MAX, got '" + tok + "'");
    }
  }

  int column(const std::string& name) const {
    const auto it = col_index_.find(name);
    if (it == col_index_.end()) fail("unknown column '" + name + "'");
    return it->second;
  }

  // Row lookup: >= 0 constraint row, -1 objective, -2 free row (ignored).
  int row(const std::string& name) const {
    const auto it = row_index_.find(name);
    if (it == row_index_.end()) fail("unknown row '" + name + "'");
    return it->second;
  }

  void data(const std::vector<std::string>& t) {
    switch (section_) {
      case Section::kNone:
      case Section::kName: fail("data line before ROWS");
      case Section::kObjSense:
        if (t.size() != 1) fail("OBJSENSE expects one word (MIN or MAX)");
        sense(t[0]);
        return;
      case Section::kRows: rows_line(t); return;
      case Section::kColumns: columns_line(t); return;
      case Section::kRhs: rhs_line(t, false); return;
      case Section::kRanges: rhs_line(t, true); return;
      case Section::kBounds: bounds_line(t); return;
      case Section::kQuadObj:
      case Section::kQMatrix: quad_line(t); return;
      case Section::kEnd: return;
    }
  }

  void rows_line(const std::vector<std::string>& t) {
    if (t.size() != 2) fail("ROWS line needs a type (N, E, L, G) and a name");
    const std::string type = upper(t[0]);
    if (row_index_.count(t[1]) != 0) fail("duplicate row '" + t[1] + "'");
    if (type == "N") {
      if (model_.objective_row.empty()) {
        model_.objective_row = t[1];
        row_index_[t[1]] = -1;
      } else {
        row_index_[t[1]] = -2;
      }
      return;
    }
    if (type != "E" && type != "L" && type != "G") {
      fail("row type must be N, E, L or G, got '" + t[0] + "'");
    }
    row_index_[t[1]] = model_.num_rows();
    model_.row_names.push_back(t[1]);
    model_.row_types.push_back(type[0]);
    rhs_.push_back(0.0);
    range_.push_back(std::nan(""));
  }

  void columns_line(const std::vector<std::string>& t) {
    if (t.size() >= 3 && (t[1] == "'MARKER'" || upper(t[1]) == "MARKER")) return;
    if (t.size() != 3 && t.size() != 5) fail("COLUMNS line needs: column row value [row value]");
    int col = 0;
    const auto it = col_index_.find(t[0]);
    if (it == col_index_.end()) {
      col = model_.num_columns();
      col_index_[t[0]] = col;
      model_.column_names.push_back(t[0]);
      model_.objective.push_back(0.0);
    } else {
      col = it->second;
    }
    for (std::size_t k = 1; k + 1 < t.size(); k += 2) {
      const int r = row(t[k]);
      const double v = number(t[k + 1], "a matrix coefficient");
      if (!std::isfinite(v)) fail("matrix coefficient must be finite, got '" + t[k + 1] + "'");
      if (!seen_entries_.insert({r, col}).second) {
        fail("duplicate entry for column '" + t[0] + "' in row '" + t[k] + "'");
      }
      if (r == -1) {
        model_.objective[static_cast<std::size_t>(col)] = v;
      } else if (r >= 0) {
        model_.constraint_entries.push_back({r, col, v});
      }
    }
  }

  // RHS and RANGES: [set] row value [row value]; only the first set is used.
  void rhs_line(const std::vector<std::string>& t, bool ranges) {
    const char* what = ranges ? "RANGES" : "RHS";
    if (t.size() < 2 || t.size() > 5) fail(std::string(what) + " line needs: [set] row value [row value]");
    std::size_t k = 0;
    std::string set;
    if (t.size() % 2 == 1) {
      set = t[0];
      k = 1;
    }
    std::string& first = ranges ? range_set_ : rhs_set_;
    if (first.empty()) first = set.empty() ? std::string("\x01") : set;
    if (first != (set.empty() ? std::string("\x01") : set)) return;  // later sets ignored
    for (; k + 1 < t.size(); k += 2) {
      const int r = row(t[k]);
      const double v = number(t[k + 1], ranges ? "a range" : "a right-hand side");
      if (!std::isfinite(v)) fail(std::string(what) + " value must be finite, got '" + t[k + 1] + "'");
      if (r == -2) continue;
      if (ranges) {
        if (r == -1) fail("RANGES on the objective row '" + t[k] + "'");
        range_[static_cast<std::size_t>(r)] = v;
      } else if (r == -1) {
        model_.objective_constant = -v;
      } else {
        rhs_[static_cast<std::size_t>(r)] = v;
      }
    }
  }

  void bounds_line(const std::vector<std::string>& t) {
    if (t.empty()) return;
    const std::string type = upper(t[0]);
    const bool needs_value = type == "UP" || type == "LO" || type == "FX" || type == "LI" ||
                             type == "UI";
    const bool no_value = type == "FR" || type == "MI" || type == "PL" || type == "BV";
    if (!needs_value && !no_value) {
      fail("bound type must be one of UP LO FX FR MI PL BV LI UI, got '" + t[0] + "'");
    }
    // type [set] column [value]
    std::size_t col_tok = 0;
    std::size_t val_tok = 0;
    if (needs_value) {
      if (t.size() == 4) {
        col_tok = 2;
        val_tok = 3;
      } else if (t.size() == 3) {
        if (col_index_.count(t[1]) == 0 && col_index_.count(t[2]) != 0) {
          fail("bound " + type + " needs: " + type + " [set] column value (value missing)");
        }
        col_tok = 1;
        val_tok = 2;
      } else {
        fail("bound " + type + " needs: " + type + " [set] column value");
      }
    } else {
      if (t.size() == 3 || (t.size() == 4 && type == "BV")) {
        col_tok = 2;
      } else if (t.size() == 2) {
        col_tok = 1;
      } else {
        fail("bound " + type + " needs: " + type + " [set] column");
      }
    }
    if (col_tok == 2) {
      if (bound_set_.empty()) bound_set_ = t[1];
      if (bound_set_ != t[1]) return;  // later bound sets ignored
    }
    const auto c = static_cast<std::size_t>(column(t[col_tok]));
    ensure_bounds();
    double& lo = model_.column_lower[c];
    double& hi = model_.column_upper[c];
    const double v = val_tok != 0 ? number(t[val_tok], "a bound value") : 0.0;
    if (type == "UP" || type == "UI") {
      if (v < 0.0 && lo == 0.0 && !lower_set_[c]) lo = -kInf;
      hi = v;
    } else if (type == "LO" || type == "LI") {
      lo = v;
      lower_set_[c] = true;
    } else if (type == "FX") {
      if (!std::isfinite(v)) fail("FX bound must be finite, got '" + t[val_tok] + "'");
      lo = v;
      hi = v;
      lower_set_[c] = true;
    } else if (type == "FR") {
      lo = -kInf;
      hi = kInf;
      lower_set_[c] = true;
    } else if (type == "MI") {
      lo = -kInf;
      lower_set_[c] = true;
    } else if (type == "PL") {
      hi = kInf;
    } else {  // BV: continuous relaxation [0, 1]
      lo = 0.0;
      hi = 1.0;
      lower_set_[c] = true;
    }
  }

  void quad_line(const std::vector<std::string>& t) {
    const bool full = section_ == Section::kQMatrix;
    if (t.size() != 3) fail(std::string(full ? "QMATRIX" : "QUADOBJ") + " line needs: column column value");
    const int i = column(t[0]);
    const int j = column(t[1]);
    const double v = number(t[2], "a Hessian entry");
    if (!std::isfinite(v)) fail("Hessian entry must be finite, got '" + t[2] + "'");
    if (full) {
      if (!q_entries_.emplace(std::make_pair(i, j), v).second) {
        fail("duplicate QMATRIX entry (" + t[0] + ", " + t[1] + ")");
      }
    } else {
      const auto key = std::make_pair(std::max(i, j), std::min(i, j));
      if (!q_entries_.emplace(key, v).second) {
        fail("duplicate QUADOBJ entry (" + t[0] + ", " + t[1] +
             "): give each off-diagonal pair once (lower triangle)");
      }
    }
  }

  void ensure_bounds() {
    const auto n = static_cast<std::size_t>(model_.num_columns());
    if (model_.column_lower.size() < n) {
      model_.column_lower.resize(n, 0.0);
      model_.column_upper.resize(n, kInf);
      lower_set_.resize(n, false);
    }
  }

  void finish() {
    ensure_bounds();
    // Row bounds from type, RHS and RANGES.
    const auto m = static_cast<std::size_t>(model_.num_rows());
    model_.row_lower.resize(m);
    model_.row_upper.resize(m);
    for (std::size_t r = 0; r < m; ++r) {
      const double b = rhs_[r];
      const double R = range_[r];
      const bool has_range = !std::isnan(R);
      switch (model_.row_types[r]) {
        case 'E':
          model_.row_lower[r] = b;
          model_.row_upper[r] = b;
          if (has_range) {
            if (R >= 0.0) {
              model_.row_upper[r] = b + R;
            } else {
              model_.row_lower[r] = b + R;
            }
          }
          break;
        case 'L':
          model_.row_lower[r] = has_range ? b - std::abs(R) : -kInf;
          model_.row_upper[r] = b;
          break;
        default:  // 'G'
          model_.row_lower[r] = b;
          model_.row_upper[r] = has_range ? b + std::abs(R) : kInf;
          break;
      }
    }
    for (const auto& [key, v] : q_entries_) {
      const auto [i, j] = key;
      if (quad_kind_ == Section::kQMatrix) {
        const auto mirror = q_entries_.find({j, i});
        if (mirror == q_entries_.end() || mirror->second != v) {
          fail("QMATRIX is not symmetric at (" + model_.column_names[static_cast<std::size_t>(i)] +
               ", " + model_.column_names[static_cast<std::size_t>(j)] + ")");
        }
        model_.hessian_entries.push_back({i, j, v});
      } else {
        model_.hessian_entries.push_back({i, j, v});
        if (i != j) model_.hessian_entries.push_back({j, i, v});
      }
    }
  }

  std::istream& in_;
  std::string source_;
  int line_no_ = 0;
  Section section_ = Section::kNone;
  Section quad_kind_ = Section::kNone;
  bool saw_rows_ = false;
  QpsModel model_;
  std::unordered_map<std::string, int> row_index_;
  std::unordered_map<std::string, int> col_index_;
  std::map<std::pair<int, int>, double> q_entries_;
  struct PairHash {
    std::size_t operator()(const std::pair<int, int>& p) const noexcept {
      return std::hash<long long>()((static_cast<long long>(p.first) << 32) ^ static_cast<unsigned>(p.second));
    }
  };
  std::unordered_set<std::pair<int, int>, PairHash> seen_entries_;
  std::vector<double> rhs_;
  std::vector<double> range_;
  std::vector<bool> lower_set_;
  std::string rhs_set_;
  std::string range_set_;
  std::string bound_set_;
};

}  // namespace

QpsModel parse_qps(std::istream& in, const std::string& source) { return Parser(in, source).run(); }

QpsModel read_qps(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw QpsError(file.string() + ": cannot open file");
  return parse_qps(in, file.string());
}

DenseQp to_dense_qp(const QpsModel& model, int max_variables) {
  const int n = model.num_columns();
  if (n > max_variables) {
    throw QpsError(model.name + ": " + std::to_string(n) + " variables exceed the dense limit of " +
                   std::to_string(max_variables));
  }
  DenseQp out;
  for (int r = 0; r < model.num_rows(); ++r) {
    const auto k = static_cast<std::size_t>(r);
    if (model.row_lower[k] == model.row_upper[k]) {
      out.eq_rows.push_back(r);
    } else {
      out.ineq_rows.push_back(r);
    }
  }
  const int n_eq = static_cast<int>(out.eq_rows.size());
  const int n_ineq = static_cast<int>(out.ineq_rows.size());
  out.problem = QpProblem({n, n_eq, n_ineq});
  QpProblem& p = out.problem;
  std::vector<int> position(static_cast<std::size_t>(model.num_rows()));
  for (int i = 0; i < n_eq; ++i) position[static_cast<std::size_t>(out.eq_rows[static_cast<std::size_t>(i)])] = i;
  for (int i = 0; i < n_ineq; ++i) position[static_cast<std::size_t>(out.ineq_rows[static_cast<std::size_t>(i)])] = i;
  const double sign = model.maximize ? -1.0 : 1.0;
  out.negated = model.maximize;
  out.objective_constant = sign * model.objective_constant;
  for (int j = 0; j < n; ++j) {
    const auto k = static_cast<std::size_t>(j);
    p.g()(j) = sign * model.objective[k];
    p.x_lower()(j) = model.column_lower[k];
    p.x_upper()(j) = model.column_upper[k];
  }
  for (const QpsEntry& e : model.hessian_entries) p.H()(e.row, e.col) += sign * e.value;
  for (const QpsEntry& e : model.constraint_entries) {
    const auto r = static_cast<std::size_t>(e.row);
    if (model.row_lower[r] == model.row_upper[r]) {
      p.A()(position[r], e.col) = e.value;
    } else {
      p.C()(position[r], e.col) = e.value;
    }
  }
  for (int i = 0; i < n_eq; ++i) {
    p.b()(i) = model.row_lower[static_cast<std::size_t>(out.eq_rows[static_cast<std::size_t>(i)])];
  }
  for (int i = 0; i < n_ineq; ++i) {
    const auto r = static_cast<std::size_t>(out.ineq_rows[static_cast<std::size_t>(i)]);
    p.l()(i) = model.row_lower[r];
    p.u()(i) = model.row_upper[r];
  }
  return out;
}

void write_qps(const QpProblem& problem, const std::string& name, std::ostream& out) {
  const QpDimensions d = problem.dims();
  const auto H = problem.H();
  const auto A = problem.A();
  const auto C = problem.C();
  auto num = [](double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return std::string(buf);
  };
  auto finite_row = [&](int i) { return problem.l()(i) > -kInf || problem.u()(i) < kInf; };
  out << "NAME " << (name.empty() ? std::string("QP") : name) << "\n";
  out << "ROWS\n N obj\n";
  for (int i = 0; i < d.n_eq; ++i) out << " E e" << i << "\n";
  for (int i = 0; i < d.n_ineq; ++i) {
    if (!finite_row(i)) continue;
    const double lo = problem.l()(i);
    const double hi = problem.u()(i);
    out << (lo == hi ? " E c" : lo > -kInf ? " G c" : " L c") << i << "\n";
  }
  out << "COLUMNS\n";
  for (int j = 0; j < d.n; ++j) {
    bool any = false;
    if (problem.g()(j) != 0.0) {
      out << " x" << j << " obj " << num(problem.g()(j)) << "\n";
      any = true;
    }
    for (int i = 0; i < d.n_eq; ++i) {
      if (A(i, j) == 0.0) continue;
      out << " x" << j << " e" << i << " " << num(A(i, j)) << "\n";
      any = true;
    }
    for (int i = 0; i < d.n_ineq; ++i) {
      if (C(i, j) == 0.0 || !finite_row(i)) continue;
      out << " x" << j << " c" << i << " " << num(C(i, j)) << "\n";
      any = true;
    }
    if (!any) out << " x" << j << " obj 0\n";  // declares the column
  }
  out << "RHS\n";
  for (int i = 0; i < d.n_eq; ++i) {
    if (problem.b()(i) != 0.0) out << " rhs e" << i << " " << num(problem.b()(i)) << "\n";
  }
  for (int i = 0; i < d.n_ineq; ++i) {
    if (!finite_row(i)) continue;
    const double lo = problem.l()(i);
    const double v = lo > -kInf ? lo : problem.u()(i);
    if (v != 0.0) out << " rhs c" << i << " " << num(v) << "\n";
  }
  out << "RANGES\n";
  for (int i = 0; i < d.n_ineq; ++i) {
    const double lo = problem.l()(i);
    const double hi = problem.u()(i);
    if (lo > -kInf && hi < kInf && lo != hi) out << " rng c" << i << " " << num(hi - lo) << "\n";
  }
  out << "BOUNDS\n";
  for (int j = 0; j < d.n; ++j) {
    const double lo = problem.x_lower()(j);
    const double hi = problem.x_upper()(j);
    if (lo == hi) {
      out << " FX bnd x" << j << " " << num(lo) << "\n";
      continue;
    }
    if (lo == -kInf && hi == kInf) {
      out << " FR bnd x" << j << "\n";
      continue;
    }
    if (lo == -kInf) {
      out << " MI bnd x" << j << "\n";
    } else {
      out << " LO bnd x" << j << " " << num(lo) << "\n";
    }
    if (hi < kInf) out << " UP bnd x" << j << " " << num(hi) << "\n";
  }
  out << "QUADOBJ\n";
  for (int j = 0; j < d.n; ++j) {
    for (int i = j; i < d.n; ++i) {
      if (H(i, j) != 0.0) out << " x" << j << " x" << i << " " << num(H(i, j)) << "\n";
    }
  }
  out << "ENDATA\n";
  if (!out) throw std::runtime_error("write_qps: writing problem '" + name + "' failed");
}

}  // namespace comand::control::qp
