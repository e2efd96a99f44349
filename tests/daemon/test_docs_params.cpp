// Every controller parameter name shown in README.md and docs/*.md exists in the registry
// (control/params.hpp), so the docs cannot show gains that do not exist (docs/comanctl.md once
// showed wbc.w_com and gait.step_period_s).
#include "control/params.hpp"
#include "tests/support/paths.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace comand {
namespace {

namespace fs = std::filesystem;

std::vector<fs::path> documents() {
  std::vector<fs::path> out = {test::source_dir() / "README.md"};
  for (const auto& e : fs::directory_iterator(test::source_dir() / "docs")) {
    if (e.path().extension() == ".md") out.push_back(e.path());
  }
  return out;
}

// A dotted name whose first part is a parameter layer; the parts are file-name free (no .cpp,
// .hpp, .md, .yaml: those are source files such as controller.cpp).
const std::regex kName(R"((^|[^A-Za-z0-9_./-])((wbc|gait|contact|controller|estimator)(\.[a-z_][a-z0-9_]*)+)(\.?))");

TEST(DocsParams, EveryShownParameterExists) {
  std::set<std::string> prefixes;  // "gait.mpc" as in `gains list gait.mpc.`
  for (const auto& s : control::controller_param_specs()) {
    for (std::size_t p = s.name.find('.'); p != std::string::npos; p = s.name.find('.', p + 1))
      prefixes.insert(s.name.substr(0, p));
  }
  // Dotted names of the status result (comanctl status), not parameters.
  const std::set<std::string> status_fields = {"gait.phase", "gait.steps"};
  const auto starts_some_param = [](const std::string& prefix) {
    for (const auto& s : control::controller_param_specs())
      if (s.name.rfind(prefix, 0) == 0) return true;
    return false;
  };
  int checked = 0;
  for (const fs::path& doc : documents()) {
    std::ifstream file(doc);
    const std::string text((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
    std::istringstream in(text);
    for (std::string line; std::getline(in, line);) {
      // Examples of the error for a name that does not exist show one on purpose.
      if (line.find("unknown parameter") != std::string::npos ||
          line.find("unknown controller parameter") != std::string::npos)
        continue;
      for (auto it = std::sregex_iterator(line.begin(), line.end(), kName); it != std::sregex_iterator(); ++it) {
        const std::string name = (*it)[2];
        const std::string last = name.substr(name.rfind('.') + 1);
        if (last == "cpp" || last == "hpp" || last == "md" || last == "yaml" || last == "h") continue;
        if (status_fields.count(name) > 0) continue;
        // The command of an "unknown parameter 'NAME'" example shown next to its answer.
        if (text.find("unknown parameter '" + name + "'") != std::string::npos) continue;
        ++checked;
        if (control::find_controller_param(name) != nullptr) continue;
        // A prefix is fine where it is written as one ("gait.mpc." or "gait.mpc.*") or given to
        // `gains list PREFIX` (a string prefix).
        const bool as_prefix = ((*it)[5] == "." && prefixes.count(name) > 0) ||
                               (line.find("gains list " + name) != std::string::npos && starts_some_param(name));
        EXPECT_TRUE(as_prefix) << doc.filename().string() << ": '" << name
                               << "' is not a controller parameter (closest: '"
                               << control::closest_controller_param(name) << "')";
      }
    }
  }
  EXPECT_GT(checked, 50) << "the pattern found too few names: it no longer matches the docs";
}

// The table of docs/parameters.md (scripts/gen-parameters-doc.py) lists every parameter with its
// built-in default: a default changed in the code without regenerating the table fails here.
TEST(DocsParams, TheParameterTableShowsEveryDefault) {
  std::ifstream file(test::source_dir() / "docs" / "parameters.md");
  const std::regex row(R"(^\| `([a-z_.0-9]+)` \| ([^|]+) \|)");
  const control::ControllerConfig defaults{};
  std::set<std::string> seen;
  for (std::string line; std::getline(file, line);) {
    std::smatch m;
    if (!std::regex_search(line, m, row)) continue;
    const std::string name = m[1];
    std::string shown = m[2];
    while (!shown.empty() && shown.back() == ' ') shown.pop_back();
    const control::ParamSpec* spec = control::find_controller_param(name);
    ASSERT_NE(spec, nullptr) << "docs/parameters.md lists unknown parameter '" << name << "'";
    seen.insert(name);
    const double value = spec->get(defaults);
    if (spec->kind == control::ParamKind::kBoolean) {
      EXPECT_EQ(shown, value != 0.0 ? "true" : "false") << name;
    } else {
      double parsed = 0.0;
      ASSERT_NO_THROW(parsed = std::stod(shown)) << name << ": '" << shown << "'";
      EXPECT_NEAR(parsed, value, 1e-6 * std::max(1.0, std::abs(value)))
          << "docs/parameters.md shows " << shown << " as the default of " << name
          << ", the registry has " << value << " (run scripts/gen-parameters-doc.py)";
    }
  }
  for (const auto& s : control::controller_param_specs())
    EXPECT_EQ(seen.count(s.name), 1U) << s.name << " is missing from the table of docs/parameters.md";
}

}  // namespace
}  // namespace comand
