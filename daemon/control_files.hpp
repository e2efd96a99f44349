#pragma once
// Files the control socket reads and writes on a client's behalf (gains load/save, docs/safety.md
// "Security"). A path is accepted only when it is absolute, names a `.yaml`/`.yml` file inside one
// of the configured gains directories and is not the daemon's configuration file. It is opened by
// walking from the directory component by component with O_NOFOLLOW, so no component may be a
// symbolic link; only regular files up to a size limit are read. Writes go to a temporary file
// with a random name created exclusively (O_EXCL) in the target's directory, then fsync, rename,
// fsync of the directory. Error messages name the path and the reason, never the file's content.
// Not real-time code.

#include <sys/types.h>

#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace comand::daemon {

struct GainsFilePolicy {
  std::vector<std::filesystem::path> directories;  // absolute; empty: no file access at all
  std::size_t max_bytes = std::size_t{256} * 1024;  // larger files are refused
  std::filesystem::path daemon_config;              // never read or written as a gains file
};

// An accepted gains file: the allowed directory (canonical) and the path below it.
struct GainsFileLocation {
  std::filesystem::path directory;  // canonical allowed directory
  std::filesystem::path relative;   // normalised, no "..", at least one component
  [[nodiscard]] std::filesystem::path full() const { return directory / relative; }
};

// Checks `requested` against the policy (lexically; symlinks are refused later, when opening).
// Throws std::runtime_error naming the path and the rule it breaks.
[[nodiscard]] GainsFileLocation locate_gains_file(const GainsFilePolicy& policy,
                                                  const std::filesystem::path& requested);

// Reads a gains file: regular file, at most policy.max_bytes, no symlinked component, opened
// without blocking (a FIFO or device is refused, never opened for reading). Throws
// std::runtime_error naming the path and the reason.
[[nodiscard]] std::string read_gains_file(const GainsFilePolicy& policy,
                                          const GainsFileLocation& where);

// Replaces a gains file atomically (see write_file_atomically_at()). An existing target that is not
// a regular file (a symlink, directory, FIFO) is refused. Throws std::runtime_error.
void write_gains_file(const GainsFilePolicy& policy, const GainsFileLocation& where,
                      std::string_view content, mode_t mode = 0644);

// Parses a controller parameter file (the format of control::parse_controller_params(): nested
// maps or dotted keys) into (registered name, value) pairs, strictly: duplicate keys at any level,
// unknown names, wrong types and out-of-range values are errors. Messages name `origin`, the line
// and column and, for registered parameters, the parameter name; never text from the file.
[[nodiscard]] std::vector<std::pair<std::string, double>> parse_gains_yaml(
    const std::string& text, const std::string& origin);

}  // namespace comand::daemon
