// QPS reader and coman-qp: classic Hock–Schittkowski QPs written from their published definitions
// (tests/data/qp, sources in each file), every section and bound rule, and malformed input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "control/qp/qp_solver.hpp"
#include "control/qp/qps_reader.hpp"
#include "tests/support/paths.hpp"

namespace comand::control::qp {
namespace {

std::filesystem::path data(const std::string& name) {
  return test::source_dir() / "tests" / "data" / "qp" / name;
}

struct Solved {
  QpStatus status;
  double objective;  // in the file's sense, constant included
  double kkt_max;
};

Solved solve_file(const std::string& name) {
  const QpsModel model = read_qps(data(name));
  DenseQp dense = to_dense_qp(model);
  QpSolver solver(dense.problem.dims());
  const QpStatus st = solver.solve(dense.problem, {});
  const double f = solver.info().objective + dense.objective_constant;
  return {st, dense.negated ? -f : f, solver.info().kkt.max()};
}

// Optimal objectives: Hock & Schittkowski (1981), also listed by Maros & Mészáros (1999); the exact
// rational values follow from the published solutions.
TEST(Qps, HockSchittkowskiProblemsReachPublishedOptima) {
  struct Case {
    const char* file;
    double objective;
  };
  const Case cases[] = {{"hs21.qps", -99.96},         {"hs35.qps", 1.0 / 9.0},
                        {"hs35_qmatrix.qps", 1.0 / 9.0}, {"hs51.qps", 0.0},
                        {"hs53.qps", 176.0 / 43.0},   {"hs76.qps", -103.0 / 22.0},
                        {"hs118.qps", 664.82045},     {"lp_small.qps", -2.8},
                        {"lp_small_max.qps", 2.8}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    const Solved s = solve_file(c.file);
    ASSERT_EQ(s.status, QpStatus::kOptimal);
    EXPECT_NEAR(s.objective, c.objective, 1e-9 * (1.0 + std::abs(c.objective)));
    EXPECT_LE(s.kkt_max, 1e-9);
  }
}

TEST(Qps, Hs118StructureIsReadAsWritten) {
  const QpsModel m = read_qps(data("hs118.qps"));
  EXPECT_EQ(m.name, "HS118");
  EXPECT_EQ(m.num_columns(), 15);
  EXPECT_EQ(m.num_rows(), 17);
  EXPECT_EQ(m.hessian_entries.size(), 15U);
  // A1 (L, rhs 6, range 13), B1 (G, rhs −7, range 14), C1 (E, rhs −7, range +13).
  EXPECT_EQ(m.row_types[0], 'L');
  EXPECT_DOUBLE_EQ(m.row_lower[0], -7.0);
  EXPECT_DOUBLE_EQ(m.row_upper[0], 6.0);
  EXPECT_DOUBLE_EQ(m.row_lower[1], -7.0);
  EXPECT_DOUBLE_EQ(m.row_upper[1], 7.0);
  EXPECT_EQ(m.row_types[2], 'E');
  EXPECT_DOUBLE_EQ(m.row_lower[2], -7.0);
  EXPECT_DOUBLE_EQ(m.row_upper[2], 6.0);
  const DenseQp d = to_dense_qp(m);
  EXPECT_EQ(d.problem.dims().n_eq, 0);
  EXPECT_EQ(d.problem.dims().n_ineq, 17);
  EXPECT_DOUBLE_EQ(d.problem.x_lower()(1), 43.0);
  EXPECT_DOUBLE_EQ(d.problem.x_upper()(14), 60.0);
}

constexpr const char* kAllFeatures = R"(* every section and rule
NAME   FEATURES
ROWS
 N  COST
 E  EQ
 E  EQNEG
 L  LE
 G  GE
 N  FREEROW
 E  PLAIN
COLUMNS
    MARKER    'MARKER'  'INTORG'
    X1  COST  1.5  EQ  1.0
    X1  FREEROW  9.0
    MARKER    'MARKER'  'INTEND'
    X2  EQNEG  2.0  LE  3.0
    X3  GE  -1.0  PLAIN  1.0
    X4  COST  -2.0
    X5  COST  0.0
    X6  COST  0.0
    X7  COST  0.0
    X8  COST  0.0
RHS
    SET1  COST  4.0  EQ  1.0
    SET1  EQNEG  2.0
    SET1  LE  10.0  GE  -3.0
    SET1  PLAIN  7.0
    SET2  EQ  100.0
RANGES
    RNG  EQ  2.5  EQNEG  -1.5
    RNG  LE  4.0  GE  -2.0
BOUNDS
 UP BND  X1  -1.0
 LO BND  X2  -2.0
 UP BND  X2  -1.0
 FX BND  X3  3.5
 FR BND  X4
 MI BND  X5
 UP BND  X5  5.0
 PL BND  X6
 BV BND  X7
 LO BND  X8  1e30
 UP OTHER  X6  1.0
QUADOBJ
    X1  X1  2.0
    X2  X1  0.5
    X4  X4  1.0
ENDATA
)";

TEST(Qps, AllSectionsAndBoundRules) {
  std::istringstream in(kAllFeatures);
  const QpsModel m = parse_qps(in, "features.qps");
  EXPECT_EQ(m.name, "FEATURES");
  EXPECT_EQ(m.objective_row, "COST");
  ASSERT_EQ(m.num_columns(), 8);
  ASSERT_EQ(m.num_rows(), 5);  // the free row is dropped
  EXPECT_DOUBLE_EQ(m.objective_constant, -4.0);
  EXPECT_DOUBLE_EQ(m.objective[0], 1.5);
  EXPECT_DOUBLE_EQ(m.objective[3], -2.0);
  // E with positive range: [b, b + R]; E with negative range: [b + R, b]; L: [b − |R|, b];
  // G: [b, b + |R|]; E without range: b. The second RHS set is ignored.
  EXPECT_DOUBLE_EQ(m.row_lower[0], 1.0);
  EXPECT_DOUBLE_EQ(m.row_upper[0], 3.5);
  EXPECT_DOUBLE_EQ(m.row_lower[1], 0.5);
  EXPECT_DOUBLE_EQ(m.row_upper[1], 2.0);
  EXPECT_DOUBLE_EQ(m.row_lower[2], 6.0);
  EXPECT_DOUBLE_EQ(m.row_upper[2], 10.0);
  EXPECT_DOUBLE_EQ(m.row_lower[3], -3.0);
  EXPECT_DOUBLE_EQ(m.row_upper[3], -1.0);
  EXPECT_DOUBLE_EQ(m.row_lower[4], 7.0);
  EXPECT_DOUBLE_EQ(m.row_upper[4], 7.0);
  // UP < 0 with default lower bound: lower becomes −inf. Explicit LO is kept.
  EXPECT_EQ(m.column_lower[0], -kInf);
  EXPECT_DOUBLE_EQ(m.column_upper[0], -1.0);
  EXPECT_DOUBLE_EQ(m.column_lower[1], -2.0);
  EXPECT_DOUBLE_EQ(m.column_upper[1], -1.0);
  EXPECT_DOUBLE_EQ(m.column_lower[2], 3.5);
  EXPECT_DOUBLE_EQ(m.column_upper[2], 3.5);
  EXPECT_EQ(m.column_lower[3], -kInf);
  EXPECT_EQ(m.column_upper[3], kInf);
  EXPECT_EQ(m.column_lower[4], -kInf);
  EXPECT_DOUBLE_EQ(m.column_upper[4], 5.0);
  EXPECT_DOUBLE_EQ(m.column_lower[5], 0.0);
  EXPECT_EQ(m.column_upper[5], kInf);  // the second bound set (OTHER) is ignored
  EXPECT_DOUBLE_EQ(m.column_lower[6], 0.0);
  EXPECT_DOUBLE_EQ(m.column_upper[6], 1.0);
  EXPECT_EQ(m.column_lower[7], kInf);  // 1e30 means infinity
  // QUADOBJ lower triangle is mirrored.
  const DenseQp d = to_dense_qp(m);
  EXPECT_DOUBLE_EQ(d.problem.H()(0, 0), 2.0);
  EXPECT_DOUBLE_EQ(d.problem.H()(0, 1), 0.5);
  EXPECT_DOUBLE_EQ(d.problem.H()(1, 0), 0.5);
  EXPECT_DOUBLE_EQ(d.problem.H()(3, 3), 1.0);
  // Equal row bounds -> equality rows (PLAIN), others inequalities in file order.
  EXPECT_EQ(d.problem.dims().n_eq, 1);
  EXPECT_EQ(d.problem.dims().n_ineq, 4);
  EXPECT_DOUBLE_EQ(d.problem.b()(0), 7.0);
  EXPECT_DOUBLE_EQ(d.problem.A()(0, 2), 1.0);
  EXPECT_DOUBLE_EQ(d.problem.C()(2, 1), 3.0);
  // A lower bound of +inf makes the problem infeasible, not a crash.
  QpSolver s(d.problem.dims());
  EXPECT_EQ(s.solve(d.problem, {}), QpStatus::kInfeasible);
}

// Each malformed input must throw a QpsError naming the source and the offending line.
TEST(Qps, MalformedInputNamesFileAndLine) {
  struct Case {
    const char* text;
    int line;
    const char* words;
  };
  const Case cases[] = {
      {"NAME X\nROWS\n N OBJ\n L R1\nCOLUMNS\n X1 R2 1.0\nENDATA\n", 6, "unknown row 'R2'"},
      {"NAME X\nROWS\n N OBJ\n L R1\nCOLUMNS\n X1 R1 1.0x\nENDATA\n", 6, "expected a number"},
      {"NAME X\nROWS\n N OBJ\n Q R1\nENDATA\n", 4, "row type must be N, E, L or G"},
      {"NAME X\nROWS\n N OBJ\n L R1\n L R1\nENDATA\n", 5, "duplicate row 'R1'"},
      {"NAME X\nROWS\n N OBJ\nCOLUMNS\n X1 OBJ 1\nSOS\nENDATA\n", 6, "unknown or unsupported section 'SOS'"},
      {"NAME X\nROWS\n N OBJ\nCOLUMNS\n X1 OBJ 1\n", 5, "missing ENDATA"},
      {"NAME X\nCOLUMNS\n X1 OBJ 1\nENDATA\n", 2, "COLUMNS before ROWS"},
      {"NAME X\nROWS\n N OBJ\nCOLUMNS\n X1 OBJ 1\nBOUNDS\n XX BND X1 1\nENDATA\n", 7, "bound type"},
      {"NAME X\nROWS\n N OBJ\nCOLUMNS\n X1 OBJ 1\nBOUNDS\n UP BND X9 1\nENDATA\n", 7, "unknown column 'X9'"},
      {"NAME X\nROWS\n N OBJ\nCOLUMNS\n X1 OBJ 1\nBOUNDS\n UP BND X1\nENDATA\n", 7, "needs"},
      {"NAME X\nROWS\n N OBJ\nCOLUMNS\n X1 OBJ 1\n X2 OBJ 1\nQUADOBJ\n X1 X2 1\n X2 X1 1\nENDATA\n", 9,
       "duplicate QUADOBJ entry"},
      {"NAME X\nROWS\n N OBJ\nCOLUMNS\n X1 OBJ 1\n X2 OBJ 1\nQMATRIX\n X1 X2 1\n X2 X1 2\nENDATA\n", 10,
       "QMATRIX is not symmetric"},
      {"NAME X\nROWS\n L R1\nCOLUMNS\n X1 R1 1\nENDATA\n", 6, "no objective row"},
      {"NAME X\nROWS\n N OBJ\n L R1\nCOLUMNS\n X1 R1 1\n X1 R1 2\nENDATA\n", 7, "duplicate entry"},
      {"NAME X\nROWS\n N OBJ\n L R1\nCOLUMNS\n X1 R1\nENDATA\n", 6, "COLUMNS line needs"},
      {"NAME X\nROWS\n N OBJ\n L R1\nCOLUMNS\n X1 R1 1\nRHS\n RHS R1 nan\nENDATA\n", 8, "expected a number"},
      {"NAME X\nROWS\n N OBJ\n L R1\nCOLUMNS\n X1 R1 1\nRANGES\n RNG OBJ 1\nENDATA\n", 8,
       "RANGES on the objective row"},
      {"NAME X\nOBJSENSE\n UPWARDS\nROWS\n N OBJ\nENDATA\n", 3, "OBJSENSE must be MIN or MAX"},
      {" X1 R1 1\n", 1, "data line before ROWS"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    std::istringstream in(c.text);
    try {
      (void)parse_qps(in, "bad.qps");
      ADD_FAILURE() << "no error";
    } catch (const QpsError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("bad.qps:" + std::to_string(c.line) + ":"), std::string::npos) << what;
      EXPECT_NE(what.find(c.words), std::string::npos) << what;
    }
  }
  EXPECT_THROW((void)read_qps(data("does_not_exist.qps")), QpsError);
}

TEST(Qps, RandomMutationsEitherParseOrRaiseQpsError) {
  // Seeded mutation smoke test (a fuzz target in miniature): byte flips, deleted and duplicated
  // lines, swapped tokens. Every input must parse or throw QpsError — nothing else, no crash —
  // and whatever parses must convert and solve to a defined status.
  std::ifstream f(data("hs118.qps"));
  std::stringstream buf;
  buf << f.rdbuf();
  const std::string original = buf.str();
  std::mt19937 rng(1983);
  std::uniform_int_distribution<int> kind(0, 3);
  const char alphabet[] = " \t\nXRLGENUP0123456789.-+eE*";
  int parsed = 0;
  int rejected = 0;
  for (int trial = 0; trial < 400; ++trial) {
    std::string text = original;
    for (int m = 0; m < 3; ++m) {
      std::uniform_int_distribution<std::size_t> pos(0, text.size() - 1);
      const std::size_t at = pos(rng);
      switch (kind(rng)) {
        case 0: text[at] = alphabet[static_cast<std::size_t>(rng() % (sizeof alphabet - 1))]; break;
        case 1: {  // delete the line containing `at`
          const std::size_t b = text.rfind('\n', at);
          const std::size_t e = text.find('\n', at);
          const std::size_t from = b == std::string::npos ? 0 : b + 1;
          if (e != std::string::npos) text.erase(from, e - from + 1);
          break;
        }
        case 2: {  // duplicate the line containing `at`
          const std::size_t b = text.rfind('\n', at);
          const std::size_t e = text.find('\n', at);
          const std::size_t from = b == std::string::npos ? 0 : b + 1;
          if (e != std::string::npos) {
            const std::string line = text.substr(from, e - from + 1);
            text = text.substr(0, from) + line + text.substr(from);
          }
          break;
        }
        default: text.erase(at, 1); break;
      }
      if (text.empty()) text.push_back('\n');
    }
    std::istringstream in(text);
    try {
      const QpsModel m = parse_qps(in, "mutant.qps");
      DenseQp d = to_dense_qp(m);
      QpSolver s(d.problem.dims());
      const QpStatus st = s.solve(d.problem, {});
      EXPECT_TRUE(st == QpStatus::kOptimal || st == QpStatus::kInfeasible ||
                  st == QpStatus::kIterationLimit || st == QpStatus::kNonConvex ||
                  st == QpStatus::kInvalidInput || st == QpStatus::kNumericalFailure);
      ++parsed;
    } catch (const QpsError& e) {
      EXPECT_NE(std::string(e.what()).find("mutant.qps:"), std::string::npos) << e.what();
      ++rejected;
    }
  }
  EXPECT_GT(parsed, 10);
  EXPECT_GT(rejected, 10);
}

TEST(Qps, DenseLimitIsEnforced) {
  const QpsModel m = read_qps(data("hs118.qps"));
  EXPECT_THROW((void)to_dense_qp(m, 10), QpsError);
}

// coman-qp end to end (skipped when the program has not been built in this build tree).
std::string run(const std::string& cmd, int& exit_code) {
  std::string out;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (pipe == nullptr) return out;
  char buf[4096];
  std::size_t got = 0;
  while ((got = std::fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, got);
  const int st = pclose(pipe);
  exit_code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

TEST(ComanQp, PrintsJsonForHs118AndErrorsForMalformedFiles) {
  const std::filesystem::path exe = test::binary_dir() / "bin" / "coman-qp";
  COMAND_REQUIRE_PATH(exe);
  int code = -1;
  const std::string out = run(exe.string() + " --repeat 3 --warm " + data("hs118.qps").string(), code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_NE(out.find("\"status\": \"optimal\""), std::string::npos) << out;
  EXPECT_NE(out.find("\"objective\": 664.82045"), std::string::npos) << out;
  EXPECT_NE(out.find("\"kkt_max\""), std::string::npos) << out;
  EXPECT_NE(out.find("\"solve_time_s\""), std::string::npos) << out;
  EXPECT_NE(out.find("\"iterations\""), std::string::npos) << out;

  const std::filesystem::path bad = std::filesystem::temp_directory_path() / "comand_bad_test.qps";
  {
    std::ofstream f(bad);
    f << "NAME X\nROWS\n N OBJ\nCOLUMNS\n X1 OBJ one\nENDATA\n";
  }
  const std::string err = run(exe.string() + " " + bad.string() + " 2>&1", code);
  EXPECT_EQ(code, 1);
  EXPECT_NE(err.find(bad.string() + ":5: expected a number"), std::string::npos) << err;
  std::filesystem::remove(bad);

  // Infeasible problem: exit status 3 (solved, not optimal; 2 is a bad command line), status "infeasible".
  const std::filesystem::path inf = std::filesystem::temp_directory_path() / "comand_infeasible_test.qps";
  {
    std::ofstream f(inf);
    f << "NAME INF\nROWS\n N OBJ\n G R1\n L R2\nCOLUMNS\n X1 R1 1 R2 1\nRHS\n RHS R1 2 R2 1\n"
         "QUADOBJ\n X1 X1 1\nENDATA\n";
  }
  const std::string out_inf = run(exe.string() + " " + inf.string(), code);
  EXPECT_EQ(code, 3);
  EXPECT_NE(out_inf.find("\"status\": \"infeasible\""), std::string::npos) << out_inf;
  std::filesystem::remove(inf);
}

// write_qps → parse_qps → to_dense_qp gives back the same problem (and the same solution) for
// random problems with every kind of row and bound.
TEST(Qps, WrittenProblemsReadBackToTheSameSolution) {
  std::mt19937 rng(99);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    const int n = 5 + trial;
    const int n_eq = trial % 3;
    const int m = 2 * trial;
    QpProblem p({n, n_eq, m});
    Eigen::MatrixXd B(n, n);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) B(i, j) = normal(rng);
    p.H() = B.transpose() * B + 0.1 * Eigen::MatrixXd::Identity(n, n);
    p.H() = (0.5 * (p.H() + p.H().transpose())).eval();  // exactly symmetric: QUADOBJ holds one triangle
    Eigen::VectorXd x0(n);
    for (int i = 0; i < n; ++i) {
      p.g()(i) = normal(rng);
      x0(i) = normal(rng);
    }
    p.g()(0) = 0.0;  // a column that only appears in H
    for (int r = 0; r < n_eq; ++r)
      for (int j = 1; j < n; ++j) p.A()(r, j) = normal(rng);
    p.b() = p.A() * x0;
    for (int r = 0; r < m; ++r) {
      for (int j = 1; j < n; ++j) p.C()(r, j) = normal(rng);
      const double v = p.C().row(r).dot(x0);
      const int kind = r % 4;  // two-sided, lower only, upper only, l = u
      if (kind != 2) p.l()(r) = v - unit(rng);
      if (kind != 1) p.u()(r) = v + unit(rng);
      if (kind == 3) p.u()(r) = p.l()(r) = v;
    }
    for (int j = 0; j < n; ++j) {
      const int kind = j % 5;  // free, boxed, lower, upper, fixed
      if (kind == 1 || kind == 2) p.x_lower()(j) = x0(j) - unit(rng);
      if (kind == 1 || kind == 3) p.x_upper()(j) = x0(j) + unit(rng);
      if (kind == 4) p.x_lower()(j) = p.x_upper()(j) = x0(j);
    }
    std::stringstream text;
    write_qps(p, "RANDOM" + std::to_string(trial), text);
    const QpsModel model = parse_qps(text, "written");
    const DenseQp dense = to_dense_qp(model);
    const int fixed_rows = m / 4;  // rows r with r % 4 == 3
    EXPECT_EQ(dense.problem.dims().n, n);
    EXPECT_EQ(dense.problem.dims().n_eq + dense.problem.dims().n_ineq, n_eq + m);
    EXPECT_GE(dense.problem.dims().n_eq, n_eq + fixed_rows);
    EXPECT_EQ(dense.problem.H(), p.H());
    EXPECT_EQ(dense.problem.g(), p.g());
    EXPECT_EQ(dense.problem.x_lower(), p.x_lower());
    EXPECT_EQ(dense.problem.x_upper(), p.x_upper());
    QpSolver a(p.dims());
    QpSolver b(dense.problem.dims());
    ASSERT_EQ(a.solve(p, {}), QpStatus::kOptimal);
    ASSERT_EQ(b.solve(dense.problem, {}), QpStatus::kOptimal);
    EXPECT_LE((a.x() - b.x()).lpNorm<Eigen::Infinity>(), 1e-9);
    EXPECT_NEAR(a.info().objective, b.info().objective + dense.objective_constant, 1e-9);
  }
}

// Whole-body QPs recorded from a walk (coman-scenario --dump-qp, tests/data/qp/walk/): each is
// solved from the file to the objective the controller's solver found in that cycle (written in
// the file's header), with a KKT certificate.
TEST(Qps, RecordedWalkingQpsReachTheControllersObjective) {
  const std::filesystem::path dir = data("walk");
  ASSERT_TRUE(std::filesystem::is_directory(dir)) << dir;
  int files = 0;
  int single_support = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() != ".qps") continue;
    SCOPED_TRACE(e.path().string());
    std::ifstream in(e.path());
    std::string line;
    double recorded = std::nan("");
    while (std::getline(in, line) && !line.empty() && line[0] == '*') {
      if (line.rfind("* objective ", 0) == 0) recorded = std::stod(line.substr(12));
    }
    ASSERT_TRUE(std::isfinite(recorded));
    const QpsModel model = read_qps(e.path());
    DenseQp dense = to_dense_qp(model);
    QpSolver solver(dense.problem.dims());
    ASSERT_EQ(solver.solve(dense.problem, {}), QpStatus::kOptimal);
    EXPECT_FALSE(solver.info().regularized);
    EXPECT_NEAR(solver.info().objective + dense.objective_constant, recorded, 1e-8 * (1.0 + std::abs(recorded)));
    EXPECT_LE(solver.info().kkt.max(), 1e-8);
    single_support += dense.problem.dims().n < 30;
    ++files;
  }
  EXPECT_GE(files, 4);
  EXPECT_GE(single_support, 1);
  EXPECT_LT(single_support, files);
}

// The recorded walking QPs in recording order, like consecutive control cycles: the warm solve
// (previous working set and factorisation) reaches the cold optimum; between problems of the same
// size it ends on the previous factorisation (issue 17: warm start that pays).
TEST(Qps, RecordedWalkingQpsWarmStartedInOrderMatchCold) {
  const std::filesystem::path dir = data("walk");
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() == ".qps") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  ASSERT_GE(files.size(), 4U);
  std::vector<DenseQp> problems;
  QpDimensions max{};
  for (const auto& f : files) {
    problems.push_back(to_dense_qp(read_qps(f)));
    const QpDimensions d = problems.back().problem.dims();
    max = {std::max(max.n, d.n), std::max(max.n_eq, d.n_eq), std::max(max.n_ineq, d.n_ineq)};
  }
  QpSolver warm(max);
  QpSettings settings;
  settings.warm_start = true;
  int same_size = 0;
  int on_previous = 0;
  for (std::size_t k = 0; k < problems.size(); ++k) {
    SCOPED_TRACE(files[k].string());
    const QpProblem& p = problems[k].problem;
    QpSolver cold(p.dims());
    ASSERT_EQ(cold.solve(p, {}), QpStatus::kOptimal);
    ASSERT_EQ(warm.solve(p, settings), QpStatus::kOptimal);
    const double obj = cold.info().objective;
    EXPECT_NEAR(warm.info().objective, obj, 1e-12 * (1.0 + std::abs(obj)));
    EXPECT_LE((warm.x() - cold.x()).lpNorm<Eigen::Infinity>(),
              1e-10 * (1.0 + cold.x().lpNorm<Eigen::Infinity>()));
    EXPECT_LE((warm.y() - cold.y()).lpNorm<Eigen::Infinity>(),
              1e-8 * (1.0 + cold.y().lpNorm<Eigen::Infinity>()));
    EXPECT_LE(warm.info().kkt.max(), 1e-8);
    if (k > 0 && problems[k - 1].problem.dims() == p.dims()) {
      ++same_size;
      on_previous += warm.info().previous_factor_used || warm.info().working_set_factored;
    } else {
      EXPECT_FALSE(warm.info().previous_factor_used || warm.info().working_set_factored);
    }
  }
  EXPECT_GE(same_size, 4);
  EXPECT_GE(on_previous, same_size * 3 / 4);
}

}  // namespace
}  // namespace comand::control::qp
