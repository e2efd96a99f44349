// coman-qp: solves a QP given in QPS (free MPS with QUADOBJ/QMATRIX) with comand's dense QP solver
// and prints one JSON object: status, objective (in the file's sense, constant included),
// iterations, solve time, KKT residuals. For checking the solver against public QP test sets.
//
//   coman-qp tests/data/qp/hs118.qps
//   coman-qp --repeat 100 --warm --solution problem.qps
//
// Exit status (daemon/tools/tool_cli.hpp): 0 optimal, 1 unreadable or invalid input (message on
// stderr: file, line and what was wrong), 2 bad command line, 3 solved but not optimal
// (infeasible, iteration limit, ...).
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <iostream>
#include <string>
#include <vector>

#include "control/qp/qp_solver.hpp"
#include "control/qp/qps_reader.hpp"
#include "daemon/tools/tool_cli.hpp"

namespace {

using comand::control::qp::QpSettings;
using comand::control::qp::QpSolver;
using comand::control::qp::QpStatus;

// JSON has no infinity: encode non-finite numbers as null.
nlohmann::json number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Solve a QPS (free MPS + QUADOBJ) quadratic program with comand's QP solver; prints JSON"};
  std::string file;
  int repeat = 1;
  bool warm = false;
  bool print_solution = false;
  int max_iterations = 0;
  int max_dense = 5000;
  QpSettings settings;
  app.add_option("file", file, "QPS file")->required();
  app.add_option("--repeat", repeat, "solve this many times; solve_time_s is the median")
      ->check(CLI::Range(1, 100000000));
  app.add_flag("--warm", warm, "repeated solves warm start from the previous active set and reuse H's factor");
  app.add_flag("--solution", print_solution, "include x in the output");
  app.add_option("--max-iterations", max_iterations, "active-set iteration cap (0: automatic)");
  app.add_option("--feasibility-tol", settings.feasibility_tol, "constraint violation tolerance");
  app.add_option("--max-variables", max_dense, "refuse problems with more variables (dense solver)");
  app.footer("Exit codes: 0 optimal, 1 bad input (unreadable or invalid file), 2 bad command line, "
             "3 solved but not optimal (status in the JSON).");
  comand::tools::init_app(app, "coman-qp");
  if (const auto rc = comand::tools::parse(app, "coman-qp", argc, argv)) return *rc;
  settings.max_iterations = max_iterations;

  nlohmann::json out;
  out["file"] = file;
  try {
    const auto t_parse0 = std::chrono::steady_clock::now();
    const comand::control::qp::QpsModel model = comand::control::qp::read_qps(file);
    comand::control::qp::DenseQp dense = comand::control::qp::to_dense_qp(model, max_dense);
    const auto t_parse1 = std::chrono::steady_clock::now();
    const auto& dims = dense.problem.dims();
    QpSolver solver(dims);

    std::vector<double> times_s;
    times_s.reserve(static_cast<std::size_t>(repeat));
    QpStatus status = QpStatus::kInvalidInput;
    int total_iterations = 0;
    for (int k = 0; k < repeat; ++k) {
      QpSettings s = settings;
      if (warm && k > 0) {
        s.warm_start = true;
        s.hessian_unchanged = true;
      }
      const auto t0 = std::chrono::steady_clock::now();
      status = solver.solve(dense.problem, s);
      const auto t1 = std::chrono::steady_clock::now();
      times_s.push_back(std::chrono::duration<double>(t1 - t0).count());
      if (k == 0) total_iterations = solver.info().iterations;
    }
    std::vector<double> sorted = times_s;
    std::sort(sorted.begin(), sorted.end());
    const auto& info = solver.info();
    const double qp_objective = info.objective + dense.objective_constant;

    int n_bounds = 0;
    for (int j = 0; j < dims.n; ++j) {
      n_bounds += std::isfinite(dense.problem.x_lower()(j)) || std::isfinite(dense.problem.x_upper()(j));
    }
    out["name"] = model.name;
    out["n"] = dims.n;
    out["n_eq"] = dims.n_eq;
    out["n_ineq"] = dims.n_ineq;
    out["n_bounded_variables"] = n_bounds;
    out["status"] = comand::control::qp::to_string(status);
    out["objective"] = status == QpStatus::kOptimal
                           ? number(dense.negated ? -qp_objective : qp_objective)
                           : nlohmann::json();
    out["iterations"] = total_iterations;
    out["iterations_last"] = info.iterations;
    out["proximal_iterations"] = info.proximal_iterations;
    out["regularized"] = info.regularized;
    out["redundant_equalities"] = info.redundant_equalities;
    out["active_constraints"] = info.active_count;
    out["repeat"] = repeat;
    out["solve_time_s"] = sorted[sorted.size() / 2];
    out["solve_time_first_s"] = times_s.front();
    out["solve_time_min_s"] = sorted.front();
    out["parse_time_s"] = std::chrono::duration<double>(t_parse1 - t_parse0).count();
    out["kkt"] = {{"stationarity", number(info.kkt.stationarity)},
                  {"primal_eq", number(info.kkt.primal_eq)},
                  {"primal_ineq", number(info.kkt.primal_ineq)},
                  {"dual", number(info.kkt.dual)},
                  {"complementarity", number(info.kkt.complementarity)}};
    out["kkt_max"] = number(info.kkt.max());
    if (print_solution) {
      nlohmann::json x = nlohmann::json::object();
      for (int j = 0; j < dims.n; ++j) x[model.column_names[static_cast<std::size_t>(j)]] = solver.x()(j);
      out["x"] = x;
    }
    std::cout << out.dump(2) << '\n';
    return status == QpStatus::kOptimal ? comand::tools::kExitOk : 3;
  } catch (const std::exception& e) {
    std::cerr << "coman-qp: " << e.what() << '\n';
    out["status"] = "error";
    out["error"] = e.what();
    std::cout << out.dump(2) << '\n';
    return comand::tools::kExitInput;
  }
}
