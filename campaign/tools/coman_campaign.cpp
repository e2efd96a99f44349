// coman-campaign: simulation campaigns (docs/campaigns.md).
//   coman-campaign [run] CAMPAIGN.yaml [--db FILE] [--jobs N] [--slice I/N] [--max-runs K]
//   coman-campaign list CAMPAIGN.yaml            resolved runs (hash, axes)
//   coman-campaign query DB SQL                  any SQL on the results (tab separated)
//   coman-campaign export DB --csv|--json [--out FILE] [--no-timings]
//   coman-campaign summary DB [--limit-axis A] [--by A,B]
//   coman-campaign submit CAMPAIGN.yaml --dir DIR --tasks N [--wait] [--dry-run] [--sbatch-arg ARG]...
//   coman-campaign collect DIR [--db OUT]        merge the shards of a submitted campaign
// Exit status: 0 done, 1 error (message names the file), 2 bad command line, 4 incomplete
// (interrupted or --max-runs), 130 interrupted by a signal.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "campaign/campaign.hpp"
#include "campaign/database.hpp"
#include "campaign/pool.hpp"
#include "campaign/results.hpp"
#include "daemon/tools/tool_cli.hpp"

namespace cc = comand::campaign;
namespace fs = std::filesystem;

namespace {

std::pair<std::size_t, std::size_t> parse_slice(const std::string& s) {
  const auto slash = s.find('/');
  try {
    if (slash != std::string::npos) {
      const std::size_t i = std::stoul(s.substr(0, slash)), n = std::stoul(s.substr(slash + 1));
      if (n > 0 && i < n) return {i, n};
    }
  } catch (const std::exception&) {
  }
  throw std::runtime_error("--slice '" + s + "': expected I/N with 0 <= I < N");
}

fs::path default_db(const fs::path& campaign_file) { return campaign_file.stem().string() + ".sqlite"; }

void write_text(const std::string& file, const std::string& text) {
  if (file.empty() || file == "-") {
    std::cout << text;
    return;
  }
  std::ofstream out(file);
  if (!(out << text)) throw std::runtime_error("cannot write '" + file + "'");
}

// Runs argv, returns its exit status and stdout.
int run_capture(const std::vector<std::string>& argv, std::string& out) {
  int fds[2];
  if (::pipe(fds) != 0) throw std::runtime_error("pipe failed");
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(fds[1], STDOUT_FILENO);
    ::close(fds[0]);
    ::close(fds[1]);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    ::execvp(args[0], args.data());
    std::fprintf(stderr, "coman-campaign: cannot execute '%s': %s\n", args[0], std::strerror(errno));
    ::_exit(127);
  }
  ::close(fds[1]);
  char buf[4096];
  ssize_t n = 0;
  while ((n = ::read(fds[0], buf, sizeof buf)) > 0) out.append(buf, static_cast<std::size_t>(n));
  ::close(fds[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

fs::path self_exe() { return fs::read_symlink("/proc/self/exe"); }

}  // namespace

int main(int argc, char** argv) {
  // `coman-campaign CAMPAIGN.yaml ...` is `coman-campaign run CAMPAIGN.yaml ...`.
  std::vector<std::string> args(argv, argv + argc);
  static const std::vector<std::string> kCommands{"run", "list", "query", "export", "summary", "submit", "collect"};
  if (args.size() > 1 && args[1][0] != '-' &&
      std::find(kCommands.begin(), kCommands.end(), args[1]) == kCommands.end())
    args.insert(args.begin() + 1, "run");

  CLI::App app{"Simulation campaigns over comand scenarios: run, store (SQLite), summarise, Slurm"};
  app.require_subcommand(1);
  app.footer("Exit codes: 0 done, 1 bad input (the message names the file), 2 bad command line, "
             "4 incomplete (--max-runs or interrupted), 130 interrupted by a signal.");
  comand::tools::init_app(app, "coman-campaign");

  std::string campaign_file, db_file, slice = "0/1", progress = "auto", worker_log = "off";
  unsigned jobs = 1;
  std::size_t max_runs = 0;
  auto* run = app.add_subcommand("run", "run a campaign (resumes: finished runs are not redone)");
  run->add_option("campaign", campaign_file, "campaign YAML")->required()->check(CLI::ExistingFile);
  run->add_option("--db", db_file, "results database (default: <campaign>.sqlite in the working directory)");
  run->add_option("-j,--jobs", jobs, "worker processes")->check(CLI::Range(1U, 1024U));
  run->add_option("--slice", slice, "run only slice I of N (runs or bisection groups with index % N == I)");
  run->add_option("--max-runs", max_runs, "stop after this many new runs (exit status 4)");
  run->add_option("--progress", progress, "auto (bar on a TTY, lines otherwise), bar, lines, none")
      ->check(CLI::IsMember({"auto", "bar", "lines", "none"}));
  run->add_option("--worker-log-level", worker_log, "log level inside the workers (trace .. off)");

  auto* list = app.add_subcommand("list", "print the resolved runs (hash and axes); bisections: the first runs");
  list->add_option("campaign", campaign_file, "campaign YAML")->required()->check(CLI::ExistingFile);
  bool show_yaml = false;
  list->add_flag("--yaml", show_yaml, "also print each resolved scenario");

  std::string sql;
  auto* query = app.add_subcommand("query", "run SQL on a results database, tab-separated output");
  query->add_option("db", db_file, "results database")->required()->check(CLI::ExistingFile);
  query->add_option("sql", sql, "SQL statement")->required();

  std::string out_file;
  bool csv = false, json = false, no_timings = false;
  auto* exp = app.add_subcommand("export", "export the runs as CSV or JSON");
  exp->add_option("db", db_file, "results database")->required()->check(CLI::ExistingFile);
  exp->add_flag("--csv", csv, "CSV, one column per axis");
  exp->add_flag("--json", json, "JSON array, reports included");
  exp->add_option("-o,--out", out_file, "output file (default: stdout)");
  exp->add_flag("--no-timings", no_timings, "drop wall time, machine, date, slice (comparable exports)");

  std::string limit_axis, by;
  auto* sum = app.add_subcommand("summary", "success rate per axis value and limits (Markdown)");
  sum->add_option("db", db_file, "results database")->required()->check(CLI::ExistingFile);
  sum->add_option("--limit-axis", limit_axis, "axis whose survivable limit is reported (default: bisection axis or push.force_n)");
  sum->add_option("--by", by, "comma-separated axes to group the limits by (default: push.direction_deg)");
  sum->add_option("-o,--out", out_file, "output file (default: stdout)");

  std::string dir, partition, time_limit;
  std::size_t tasks = 1;
  unsigned task_jobs = 1;
  bool wait = false, dry_run = false;
  std::vector<std::string> sbatch_args;
  auto* submit = app.add_subcommand("submit", "write and submit a Slurm job array; each task runs a slice into DIR/shard-I.sqlite");
  submit->add_option("campaign", campaign_file, "campaign YAML")->required()->check(CLI::ExistingFile);
  submit->add_option("--dir", dir, "shared directory for the job script, logs and shards")->required();
  submit->add_option("--tasks", tasks, "array tasks (slices)")->check(CLI::Range(std::size_t{1}, std::size_t{100000}));
  submit->add_option("--jobs-per-task", task_jobs, "worker processes per task (--cpus-per-task)")->check(CLI::Range(1U, 1024U));
  submit->add_option("--partition", partition, "Slurm partition");
  submit->add_option("--time", time_limit, "Slurm time limit per task (e.g. 02:00:00)");
  submit->add_option("--sbatch-arg", sbatch_args, "extra sbatch argument (repeatable)");
  submit->add_flag("--wait", wait, "wait for the array to finish (sbatch --wait)");
  submit->add_flag("--dry-run", dry_run, "write the job script only");

  auto* collect = app.add_subcommand("collect", "merge the shards of a submitted campaign into one database");
  collect->add_option("dir", dir, "directory given to submit")->required()->check(CLI::ExistingDirectory);
  collect->add_option("--db", db_file, "merged database (default: DIR/results.sqlite)");
  bool partial = false;
  collect->add_flag("--partial", partial, "merge even if shards are missing or incomplete");

  std::vector<char*> cargv;
  for (auto& a : args) cargv.push_back(a.data());
  if (const auto rc = comand::tools::parse(app, "coman-campaign", static_cast<int>(cargv.size()), cargv.data()))
    return *rc;
  comand::tools::setup_logging("coman-campaign");
  spdlog::set_level(spdlog::level::warn);

  try {
    if (*run) {
      const cc::Campaign c = cc::load_campaign(campaign_file);
      cc::PoolOptions o;
      o.jobs = jobs;
      std::tie(o.slice, o.slice_count) = parse_slice(slice);
      o.max_runs = max_runs;
      o.progress = progress == "bar" ? cc::Progress::bar : progress == "lines" ? cc::Progress::lines
                 : progress == "none" ? cc::Progress::none : cc::Progress::automatic;
      o.worker_log_level = worker_log;
      cc::Database db(db_file.empty() ? default_db(campaign_file) : fs::path(db_file));
      const cc::PoolResult r = cc::run_pool(c, db, o);
      std::fprintf(stderr, "coman-campaign: %s: ran %zu (fell %zu, errors %zu), skipped %zu already finished; %s\n",
                   db.file().c_str(), r.ran, r.fell, r.errors, r.skipped,
                   r.complete ? "complete" : r.interrupted ? "interrupted (rerun to resume)" : "incomplete (rerun to resume)");
      if (r.interrupted) return 130;
      return r.complete ? 0 : 4;
    }
    if (*list) {
      const cc::Campaign c = cc::load_campaign(campaign_file);
      cc::Planner p(c);
      std::optional<cc::RunSpec> r;
      while ((r = p.next())) {
        std::cout << r->hash << "\t" << r->group << "\t" << r->index;
        for (const auto& [k, v] : r->axes) std::cout << "\t" << k << "=" << v;
        std::cout << "\n";
        if (show_yaml) std::cout << r->scenario_yaml << "\n---\n";
      }
      return 0;
    }
    if (*query) {
      const cc::Database db(db_file);
      const auto t = db.query(sql);
      for (std::size_t i = 0; i < t.columns.size(); ++i) std::cout << (i ? "\t" : "") << t.columns[i];
      std::cout << "\n";
      for (const auto& row : t.rows) {
        for (std::size_t i = 0; i < row.size(); ++i) std::cout << (i ? "\t" : "") << row[i];
        std::cout << "\n";
      }
      return 0;
    }
    if (*exp) {
      if (csv == json) throw CLI::ValidationError("export", "give exactly one of --csv, --json");
      const cc::Database db(db_file);
      cc::ExportOptions o;
      o.timings = !no_timings;
      write_text(out_file, csv ? cc::export_csv(db, o) : cc::export_json(db, o));
      return 0;
    }
    if (*sum) {
      const cc::Database db(db_file);
      std::vector<std::string> by_axes;
      std::stringstream ss(by);
      for (std::string item; std::getline(ss, item, ',');)
        if (!item.empty()) by_axes.push_back(item);
      write_text(out_file, cc::summary_markdown(db, limit_axis, by_axes));
      return 0;
    }
    if (*submit) {
      const cc::Campaign c = cc::load_campaign(campaign_file);  // fails here, not in the array
      const fs::path d = fs::absolute(dir);
      fs::create_directories(d);
      const fs::path script = d / "campaign.sbatch";
      std::ofstream s(script);
      s << "#!/bin/bash\n"
        << "#SBATCH --job-name=comand-" << c.name << "\n"
        << "#SBATCH --array=0-" << tasks - 1 << "\n"
        << "#SBATCH --ntasks=1\n"
        << "#SBATCH --cpus-per-task=" << task_jobs << "\n"
        << "#SBATCH --output=" << (d / "slurm-%A_%a.out").string() << "\n";
      if (!partition.empty()) s << "#SBATCH --partition=" << partition << "\n";
      if (!time_limit.empty()) s << "#SBATCH --time=" << time_limit << "\n";
      s << "# Written by coman-campaign submit; each task runs one slice into its own shard.\n"
        << "set -euo pipefail\n"
        << "exec '" << self_exe().string() << "' run '" << fs::absolute(campaign_file).string() << "' \\\n"
        << "  --db '" << d.string() << "'/shard-${SLURM_ARRAY_TASK_ID}.sqlite --slice ${SLURM_ARRAY_TASK_ID}/" << tasks
        << " --jobs " << task_jobs << " --progress lines\n";
      s.close();
      if (!s) throw std::runtime_error("cannot write '" + script.string() + "'");
      fs::permissions(script, fs::perms::owner_all | fs::perms::group_read | fs::perms::others_read);
      std::ofstream(d / "tasks") << tasks << "\n";
      std::cout << "coman-campaign: wrote " << script.string() << "\n";
      if (dry_run) return 0;
      std::vector<std::string> cmd{"sbatch", "--parsable"};
      if (wait) cmd.emplace_back("--wait");
      for (const auto& a : sbatch_args) cmd.push_back(a);
      cmd.push_back(script.string());
      std::string out;
      const int rc = run_capture(cmd, out);
      while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
      if (rc != 0) throw std::runtime_error("sbatch failed with status " + std::to_string(rc) + (out.empty() ? "" : ": " + out));
      std::ofstream(d / "job_id") << out << "\n";
      std::cout << "coman-campaign: submitted job array " << out << " (" << tasks << " tasks); then: coman-campaign collect "
                << d.string() << "\n";
      return 0;
    }
    if (*collect) {
      const fs::path d = dir;
      std::size_t n = 0;
      {
        std::ifstream t(d / "tasks");
        if (!(t >> n) || n == 0) throw std::runtime_error((d / "tasks").string() + ": missing or unreadable (was the directory made by submit?)");
      }
      const fs::path out = db_file.empty() ? d / "results.sqlite" : fs::path(db_file);
      std::vector<std::string> problems;
      std::vector<fs::path> shards;
      for (std::size_t i = 0; i < n; ++i) {
        const fs::path shard = d / ("shard-" + std::to_string(i) + ".sqlite");
        if (!fs::exists(shard)) {
          problems.push_back(shard.string() + ": missing");
          continue;
        }
        shards.push_back(shard);
        const cc::Database s(shard);
        if (!s.meta("slice_done." + std::to_string(i) + "/" + std::to_string(n)))
          problems.push_back(shard.string() + ": slice " + std::to_string(i) + "/" + std::to_string(n) + " not complete");
      }
      for (const auto& p : problems) std::fprintf(stderr, "coman-campaign: collect: %s\n", p.c_str());
      if (!problems.empty() && !partial) throw std::runtime_error("collect " + d.string() + ": " + std::to_string(problems.size()) + " shard(s) missing or incomplete (--partial merges anyway)");
      cc::Database db(out);
      std::size_t added = 0;
      for (const auto& s : shards) added += db.merge_from(s);
      std::fprintf(stderr, "coman-campaign: collect: %zu runs added from %zu shards into %s (%zu runs in total)\n",
                   added, shards.size(), out.c_str(), db.count());
      return 0;
    }
  } catch (const CLI::ParseError& e) {  // "export: give exactly one of --csv, --json"
    std::cerr << "coman-campaign: " << e.what() << "\nRun 'coman-campaign --help' for usage.\n";
    return comand::tools::kExitUsage;
  } catch (const std::exception& e) {
    std::cerr << "coman-campaign: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
