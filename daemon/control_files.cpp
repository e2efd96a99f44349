#include "daemon/control_files.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <charconv>
#include <cstring>
#include <optional>
#include <set>
#include <stdexcept>

#include "control/params.hpp"
#include "daemon/atomic_file.hpp"

namespace comand::daemon {

namespace fs = std::filesystem;

namespace {

[[noreturn]] void fail(const fs::path& p, const std::string& why) {
  throw std::runtime_error("gains file '" + p.string() + "': " + why);
}

std::string directory_list(const GainsFilePolicy& policy) {
  std::string out;
  for (const fs::path& d : policy.directories) out += (out.empty() ? "" : ", ") + d.string();
  return out;
}

// The relative path of `p` below `dir` when `p` is strictly inside it (lexically).
std::optional<fs::path> inside(const fs::path& p, const fs::path& dir) {
  if (dir.empty()) return std::nullopt;
  fs::path d = dir.lexically_normal();
  if (!d.has_filename()) d = d.parent_path();
  const fs::path rel = p.lexically_relative(d);
  if (rel.empty() || rel == ".") return std::nullopt;
  if (*rel.begin() == "..") return std::nullopt;
  return rel;
}

bool is_daemon_config(const GainsFilePolicy& policy, const struct stat& st) {
  if (policy.daemon_config.empty()) return false;
  struct stat cs {};
  return ::stat(policy.daemon_config.c_str(), &cs) == 0 && cs.st_dev == st.st_dev &&
         cs.st_ino == st.st_ino;
}

const char* file_kind(mode_t m) {
  if (S_ISDIR(m)) return "a directory";
  if (S_ISFIFO(m)) return "a FIFO";
  if (S_ISCHR(m)) return "a character device";
  if (S_ISBLK(m)) return "a block device";
  if (S_ISSOCK(m)) return "a socket";
  if (S_ISLNK(m)) return "a symbolic link";
  return "not a regular file";
}

std::string where(const std::string& origin, const YAML::Mark& m) {
  return origin + ":" + std::to_string(m.line + 1) + ":" + std::to_string(m.column + 1);
}

bool is_prefix_of_param(const std::string& name) {
  for (const control::ParamSpec& p : control::controller_param_specs())
    if (p.name.rfind(name + ".", 0) == 0) return true;
  return false;
}

double scalar_value(const control::ParamSpec& spec, const YAML::Node& n, const std::string& at) {
  const std::string prefix = at + ": parameter '" + spec.name + "': ";
  if (!n.IsScalar()) throw std::runtime_error(prefix + "expected a single value, got a map or list");
  const std::string& text = n.Scalar();
  if (spec.kind == control::ParamKind::kBoolean) {
    if (text == "true" || text == "True" || text == "yes" || text == "on") return 1.0;
    if (text == "false" || text == "False" || text == "no" || text == "off") return 0.0;
    throw std::runtime_error(prefix + "expected true or false");
  }
  double value = 0.0;
  const char* first = text.data();
  const char* last = first + text.size();
  if (!text.empty() && *first == '+') ++first;
  const auto r = std::from_chars(first, last, value);
  if (text.empty() || r.ec != std::errc() || r.ptr != last) {
    throw std::runtime_error(prefix + "expected " +
                             (spec.kind == control::ParamKind::kInteger ? "an integer" : "a number") +
                             " in [" + control::format_param_value(spec, spec.min) + ", " +
                             control::format_param_value(spec, spec.max) + "], got something else");
  }
  try {
    control::check_param_value(spec, value);
  } catch (const control::ParamError&) {
    throw std::runtime_error(prefix + "value out of range or of the wrong kind: expected " +
                             control::to_string(spec.kind) + " in [" +
                             control::format_param_value(spec, spec.min) + ", " +
                             control::format_param_value(spec, spec.max) + "]");
  }
  return value;
}

void collect(const YAML::Node& map, const std::string& prefix, const std::string& origin,
             std::set<std::string>& seen, std::vector<std::pair<std::string, double>>& out) {
  std::set<std::string> keys_here;
  for (const auto& kv : map) {
    const std::string at = where(origin, kv.first.Mark());
    if (!kv.first.IsScalar()) throw std::runtime_error(at + ": a key must be a plain name");
    const std::string key = kv.first.Scalar();
    if (!keys_here.insert(key).second) {
      throw std::runtime_error(at + ": duplicate key" +
                               (control::find_controller_param(prefix + key) != nullptr ||
                                        is_prefix_of_param(prefix + key)
                                    ? " '" + prefix + key + "'"
                                    : std::string()));
    }
    const std::string name = prefix + key;
    const YAML::Node& value = kv.second;
    const control::ParamSpec* spec = control::find_controller_param(name);
    if (spec == nullptr) {
      if (!is_prefix_of_param(name))
        throw std::runtime_error(at + ": unknown parameter (the key is not a registered name)");
      if (!value.IsMap()) {
        throw std::runtime_error(at + ": '" + name + "' is a group of parameters: expected a map");
      }
      collect(value, name + ".", origin, seen, out);
      continue;
    }
    if (!seen.insert(name).second)
      throw std::runtime_error(at + ": parameter '" + name + "' is given twice");
    out.emplace_back(name, scalar_value(*spec, value, at));
  }
}

}  // namespace

GainsFileLocation locate_gains_file(const GainsFilePolicy& policy, const fs::path& requested) {
  if (requested.empty()) fail(requested, "no path given");
  if (!requested.is_absolute()) fail(requested, "must be an absolute path");
  if (policy.directories.empty()) {
    fail(requested,
         "no gains directory is configured (gains_files.directories in the daemon config)");
  }
  const fs::path p = requested.lexically_normal();
  const std::string ext = p.extension().string();
  if (ext != ".yaml" && ext != ".yml") fail(requested, "the name must end in .yaml or .yml");
  for (const fs::path& dir : policy.directories) {
    std::error_code ec;
    const fs::path canonical = fs::canonical(dir, ec);
    if (ec) continue;  // a configured directory that does not exist (yet)
    std::optional<fs::path> rel = inside(p, dir);
    if (!rel) rel = inside(p, canonical);
    if (!rel) continue;
    GainsFileLocation loc{canonical, *rel};
    if (!policy.daemon_config.empty() &&
        loc.full() == fs::weakly_canonical(policy.daemon_config, ec))
      fail(requested, "is the daemon's configuration file, not a gains file");
    return loc;
  }
  fail(requested, "is outside the gains directories (" + directory_list(policy) +
                      "; gains_files.directories in the daemon config)");
}

std::string read_gains_file(const GainsFilePolicy& policy, const GainsFileLocation& loc) {
  const fs::path full = loc.full();
  const int opened = open_file_beneath(loc.directory, loc.relative, O_RDONLY | O_NONBLOCK | O_NOCTTY);
  const UniqueFd fd(opened);
  if (opened < 0) {
    const int err = -opened;
    if (err == ELOOP) fail(full, "is a symbolic link (not followed)");
    if (err == ENOENT) fail(full, "does not exist");
    fail(full, std::string("cannot open: ") + std::strerror(err));
  }
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0) fail(full, std::string("cannot stat: ") + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) fail(full, std::string("is ") + file_kind(st.st_mode) + ", not a regular file");
  if (is_daemon_config(policy, st)) fail(full, "is the daemon's configuration file, not a gains file");
  if (static_cast<std::size_t>(st.st_size) > policy.max_bytes) {
    fail(full, "is " + std::to_string(st.st_size) + " bytes; gains files are limited to " +
                   std::to_string(policy.max_bytes) + " bytes");
  }
  std::string text;
  text.resize(policy.max_bytes + 1);
  std::size_t got = 0;
  while (got < text.size()) {
    const ssize_t n = ::read(fd.get(), text.data() + got, text.size() - got);
    if (n < 0) {
      if (errno == EINTR) continue;
      fail(full, std::string("cannot read: ") + std::strerror(errno));
    }
    if (n == 0) break;
    got += static_cast<std::size_t>(n);
  }
  if (got > policy.max_bytes) {
    fail(full, "grew beyond the limit of " + std::to_string(policy.max_bytes) + " bytes while reading");
  }
  text.resize(got);
  return text;
}

void write_gains_file(const GainsFilePolicy& policy, const GainsFileLocation& loc,
                      std::string_view content, mode_t mode) {
  const fs::path full = loc.full();
  if (content.size() > policy.max_bytes) {
    fail(full, "the parameters take " + std::to_string(content.size()) +
                   " bytes, more than the limit of " + std::to_string(policy.max_bytes) + " bytes");
  }
  const UniqueFd dir(open_directory_beneath(loc.directory, loc.relative.parent_path()));
  const std::string name = loc.relative.filename().string();
  struct stat st {};
  if (::fstatat(dir.get(), name.c_str(), &st, AT_SYMLINK_NOFOLLOW) == 0) {
    if (!S_ISREG(st.st_mode))
      fail(full, std::string("exists and is ") + file_kind(st.st_mode) + "; refusing to replace it");
    if (is_daemon_config(policy, st)) fail(full, "is the daemon's configuration file, not a gains file");
  } else if (errno != ENOENT) {
    fail(full, std::string("cannot stat: ") + std::strerror(errno));
  }
  write_file_atomically_at(dir.get(), name, content, mode, full);
}

std::vector<std::pair<std::string, double>> parse_gains_yaml(const std::string& text,
                                                             const std::string& origin) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    // e.msg is one of yaml-cpp's fixed parser messages; e.what() may quote the input.
    throw std::runtime_error(where(origin, e.mark) + ": not valid YAML (" + e.msg + ")");
  }
  std::vector<std::pair<std::string, double>> values;
  if (root.IsNull()) return values;
  if (!root.IsMap()) {
    throw std::runtime_error(origin + ": expected a map of parameters at the top level");
  }
  std::set<std::string> seen;
  collect(root, "", origin, seen, values);
  return values;
}

}  // namespace comand::daemon
