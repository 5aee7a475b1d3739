#include "framework/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>

namespace kappa {

namespace {

namespace fs = std::filesystem;

// Fills `out` by `write`; throws std::runtime_error naming `path` if the stream failed.
void Fill(std::ofstream& out, const std::string& path, const std::function<void(std::ostream&)>& write) {
  errno = 0;  // what fs::status left (ENOENT for a new file) is not the stream's reason
  write(out);
  out.flush();
  if (!out) {
    throw std::runtime_error(
        fmt::format("writing '{}' failed: {}", path, errno != 0 ? std::strerror(errno) : "the stream failed"));
  }
}

// A path through /proc/self/fd or /dev/fd names an open file of this process (/dev/stdout redirected to a
// log): a stream to write into, not a file to replace (renaming over it replaced the whole log).
bool IsProcessStream(const fs::path& p) {
  const std::string s = p.string();
  return s.rfind("/proc/", 0) == 0 || s.rfind("/dev/fd/", 0) == 0 || s == "/dev/stdout" || s == "/dev/stderr" ||
         s == "/dev/stdin";
}

// The file `path` names once its symlinks are followed, even if that file does not exist yet (a dangling
// link: weakly_canonical left the link itself, which was then replaced). Sets *stream for a hop through
// /proc or /dev/fd.
fs::path FollowLinks(const std::string& path, bool* stream) {
  fs::path p = path;
  std::error_code ec;
  for (int hop = 0; hop < 40; ++hop) {
    if (IsProcessStream(p)) *stream = true;
    if (!fs::is_symlink(fs::symlink_status(p, ec))) return p;
    const fs::path next = fs::read_symlink(p, ec);
    if (ec) throw std::runtime_error(fmt::format("cannot write '{}': cannot follow the link: {}", path, ec.message()));
    p = next.is_absolute() ? next : p.parent_path() / next;
  }
  throw std::runtime_error(fmt::format("cannot write '{}': too many levels of symbolic links", path));
}

// A temporary next to `target` that did not exist before (O_EXCL): a fixed "<path>.tmp" replaced, and then
// removed, a file of the user's of that name. It takes the mode of the file it replaces (a 0600 file stayed
// private).
std::string CreateTemporary(const fs::path& target, const std::string& path) {
  static std::atomic<unsigned long> counter{0};
  struct stat existing {};
  const bool replaces = ::stat(target.c_str(), &existing) == 0 && S_ISREG(existing.st_mode);
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const std::string name = fmt::format("{}.tmp.{}.{}", target.string(), ::getpid(), counter++);
    const int fd = ::open(name.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0) {
      if (replaces) ::fchmod(fd, existing.st_mode & 07777);
      ::close(fd);
      return name;
    }
    if (errno != EEXIST) throw std::runtime_error(fmt::format("cannot write '{}': {}", path, std::strerror(errno)));
  }
  throw std::runtime_error(fmt::format("cannot write '{}': no free temporary name next to it", path));
}

}  // namespace

void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write) {
  bool stream = false;
  const fs::path target = FollowLinks(path, &stream);
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);  // through the links: what the writes would reach
  if (fs::is_directory(status)) throw std::runtime_error(fmt::format("cannot write '{}': it is a folder", path));
  if (stream || (fs::exists(status) && !fs::is_regular_file(status))) {
    // A pipe, a device, an open file of this process: written directly (renaming over /dev/full replaced
    // it, as root, with a regular file).
    std::ofstream out(path, std::ios::binary);
    if (!out) throw std::runtime_error(fmt::format("cannot write '{}': {}", path, std::strerror(errno)));
    Fill(out, path, write);
    return;
  }
  const std::string temporary = CreateTemporary(target, path);
  try {
    std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error(fmt::format("cannot write '{}': {}", path, std::strerror(errno)));
    Fill(out, path, write);
  } catch (...) {
    std::remove(temporary.c_str());
    throw;
  }
  if (std::rename(temporary.c_str(), target.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    std::remove(temporary.c_str());
    throw std::runtime_error(fmt::format("cannot move '{}' into place: {}", path, reason));
  }
}

}  // namespace kappa
