#pragma once
// Crash-safe file replacement: the new content goes to a temporary file in the same directory,
// is fsync'ed, renamed over the target, and the directory is fsync'ed. A crash at any point leaves
// either the old file or the new one, never a half-written file.

#include <filesystem>
#include <string_view>

namespace comand::daemon {

// Throws std::runtime_error naming the path and the system error; the temporary file is removed
// and the target left untouched on failure.
void write_file_atomically(const std::filesystem::path& target, std::string_view content,
                           unsigned mode = 0644);

}  // namespace comand::daemon
