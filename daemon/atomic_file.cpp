#include "daemon/atomic_file.hpp"

#include <fcntl.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

namespace comand::daemon {

namespace {

[[noreturn]] void fail(const std::string& what, const std::filesystem::path& p, int err) {
  throw std::runtime_error(what + " '" + p.string() + "': " + std::strerror(err));
}

// 12 random characters from [a-zA-Z0-9] (getrandom; the name cannot be predicted).
std::string random_suffix() {
  static constexpr char kAlphabet[] =
      "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
  unsigned char bytes[12];
  std::size_t got = 0;
  while (got < sizeof bytes) {
    const ssize_t n = ::getrandom(bytes + got, sizeof bytes - got, 0);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(std::string("getrandom(): ") + std::strerror(errno));
    }
    got += static_cast<std::size_t>(n);
  }
  std::string s;
  for (unsigned char b : bytes) s += kAlphabet[b % (sizeof kAlphabet - 1)];
  return s;
}

}  // namespace

UniqueFd::~UniqueFd() {
  if (fd_ >= 0) ::close(fd_);
}

int open_directory_beneath(const std::filesystem::path& root, const std::filesystem::path& relative) {
  int fd = ::open(root.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) fail("cannot open directory", root, errno);
  std::filesystem::path at = root;
  for (const auto& part : relative) {
    if (part.empty() || part == ".") continue;
    at /= part;
    if (part == "..") {
      ::close(fd);
      throw std::runtime_error("'" + at.string() + "': '..' is not allowed here");
    }
    const int next = ::openat(fd, part.c_str(), O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
    const int err = errno;
    ::close(fd);
    if (next < 0) {
      if (err == ELOOP || err == ENOTDIR) {
        throw std::runtime_error("'" + at.string() +
                                 "' is not a directory (symbolic links are not followed)");
      }
      fail("cannot open directory", at, err);
    }
    fd = next;
  }
  return fd;
}

int open_file_beneath(const std::filesystem::path& root, const std::filesystem::path& relative,
                      int flags) {
  const UniqueFd dir(open_directory_beneath(root, relative.parent_path()));
  const int fd = ::openat(dir.get(), relative.filename().c_str(), flags | O_NOFOLLOW | O_CLOEXEC);
  return fd >= 0 ? fd : -errno;
}

void write_file_atomically_at(int dir_fd, std::string_view name, std::string_view content,
                              unsigned mode, const std::filesystem::path& shown) {
  const std::string target(name);
  if (target.empty() || target == "." || target == ".." || target.find('/') != std::string::npos)
    throw std::runtime_error("cannot write '" + shown.string() + "': not a file name");
  std::string tmp;
  int fd = -1;
  for (int attempt = 0; attempt < 16 && fd < 0; ++attempt) {
    tmp = "." + target + ".tmp." + random_suffix();
    fd = ::openat(dir_fd, tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC,
                  static_cast<mode_t>(mode));
    if (fd < 0 && errno != EEXIST) fail("cannot create a temporary file next to", shown, errno);
  }
  if (fd < 0) fail("cannot create a temporary file next to", shown, EEXIST);
  auto abandon = [&](const char* what, int err) {
    if (fd >= 0) ::close(fd);
    ::unlinkat(dir_fd, tmp.c_str(), 0);
    fail(what, shown, err);
  };
  std::size_t done = 0;
  while (done < content.size()) {
    const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      abandon("cannot write the temporary file for", errno);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) abandon("cannot fsync", errno);
  const int rc = ::close(fd);
  fd = -1;
  if (rc != 0) abandon("cannot close", errno);
  if (::renameat(dir_fd, tmp.c_str(), dir_fd, target.c_str()) != 0)
    abandon("cannot rename the temporary file over", errno);
  (void)::fsync(dir_fd);  // durability of the rename; the file itself is already complete
}

void write_file_atomically(const std::filesystem::path& target, std::string_view content,
                           unsigned mode) {
  const std::filesystem::path dir =
      target.has_parent_path() ? target.parent_path() : std::filesystem::path(".");
  const UniqueFd dfd(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
  if (dfd.get() < 0) {
    if (errno == ENOENT || errno == ENOTDIR) {
      throw std::runtime_error("cannot write '" + target.string() + "': directory '" +
                               dir.string() + "' does not exist");
    }
    fail("cannot open the directory of", target, errno);
  }
  write_file_atomically_at(dfd.get(), target.filename().string(), content, mode, target);
}

}  // namespace comand::daemon
