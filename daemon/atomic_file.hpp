#pragma once
// Crash-safe file replacement: the new content goes to a temporary file with a random name,
// created exclusively (O_CREAT | O_EXCL | O_NOFOLLOW) in the target's directory, is fsync'ed,
// renamed over the target (rename replaces a symlink, it never follows one), and the directory is
// fsync'ed. A crash at any point leaves either the old file or the new one, never a half-written
// file; no other process can pre-create or redirect the temporary file. Not real-time code.

#include <sys/types.h>

#include <filesystem>
#include <string_view>

namespace comand::daemon {

// Owns a file descriptor (closed on destruction; negative: none).
class UniqueFd {
 public:
  explicit UniqueFd(int fd) noexcept : fd_(fd) {}
  ~UniqueFd();
  UniqueFd(const UniqueFd&) = delete;
  UniqueFd& operator=(const UniqueFd&) = delete;
  [[nodiscard]] int get() const noexcept { return fd_; }

 private:
  int fd_;
};

// Throws std::runtime_error naming the path and the system error; the temporary file is removed
// and the target left untouched on failure.
void write_file_atomically(const std::filesystem::path& target, std::string_view content,
                           unsigned mode = 0644);

// The same in the directory `dir_fd`; `name` is one path component. `shown` names the target in
// error messages.
void write_file_atomically_at(int dir_fd, std::string_view name, std::string_view content,
                              unsigned mode, const std::filesystem::path& shown);

// Opens `root` (an absolute directory) and then each component of `relative` below it with
// O_NOFOLLOW | O_DIRECTORY: no component of `relative` may be a symbolic link. Returns the
// directory's fd (O_CLOEXEC; the caller closes it). Throws std::runtime_error naming the
// component and the reason.
[[nodiscard]] int open_directory_beneath(const std::filesystem::path& root,
                                         const std::filesystem::path& relative);

// Opens the file `relative` (at least one component) below the directory `root` without following
// a symbolic link anywhere: open_directory_beneath() for its directory, then openat() of the last
// component with O_NOFOLLOW | O_CLOEXEC | `flags`. Returns the fd (the caller closes it) or
// -errno of that last openat() (-ELOOP: the file is a symbolic link); a directory component that
// is a link or missing throws as open_directory_beneath() does.
[[nodiscard]] int open_file_beneath(const std::filesystem::path& root,
                                    const std::filesystem::path& relative, int flags);

}  // namespace comand::daemon
