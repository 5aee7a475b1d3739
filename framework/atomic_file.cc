#include "kappa/framework/atomic_file.h"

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

// Flushes `path`'s data to the disk, so that the rename after it never exposes a file whose contents a
// crash lost (an empty or truncated file under the final name). Throws naming `shown` if it cannot.
void SyncFile(const std::string& path, const std::string& shown) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0 || ::fsync(fd) != 0) {
    const std::string reason = std::strerror(errno);
    if (fd >= 0) ::close(fd);
    throw std::runtime_error(fmt::format("writing '{}' failed: cannot flush it to the disk: {}", shown, reason));
  }
  ::close(fd);
}

// Makes a rename into `target`'s folder durable. Best effort: some filesystems cannot sync a folder
// (EINVAL), and the file itself is in place either way.
void SyncParent(const fs::path& target) {
  const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
  const int fd = ::open(parent.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

// What `path` leads to once its links are followed: refuses a folder; *stream is set for a pipe, a device
// or an open file of the process.
fs::path ResolveTarget(const std::string& path, bool* stream) {
  const fs::path target = FollowLinks(path, stream);
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);  // through the links: what the writes would reach
  if (fs::is_directory(status)) throw std::runtime_error(fmt::format("cannot write '{}': it is a folder", path));
  if (fs::exists(status) && !fs::is_regular_file(status)) *stream = true;
  return target;
}

}  // namespace

void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write) {
  bool stream = false;
  const fs::path target = ResolveTarget(path, &stream);
  if (stream) {
    // A pipe, a device, an open file of this process: written directly (renaming over /dev/full replaced
    // it, as root, with a regular file).
    std::ofstream out(path, std::ios::binary);
    if (!out) throw std::runtime_error(fmt::format("cannot write '{}': {}", path, std::strerror(errno)));
    Fill(out, path, write);
    return;
  }
  const std::string temporary = CreateTemporary(target, path);
  try {
    {
      std::ofstream out(temporary, std::ios::binary | std::ios::trunc);
      if (!out) throw std::runtime_error(fmt::format("cannot write '{}': {}", path, std::strerror(errno)));
      Fill(out, path, write);
    }
    SyncFile(temporary, path);
  } catch (...) {
    std::remove(temporary.c_str());
    throw;
  }
  if (std::rename(temporary.c_str(), target.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    std::remove(temporary.c_str());
    throw std::runtime_error(fmt::format("cannot move '{}' into place: {}", path, reason));
  }
  SyncParent(target);
}

std::string FileNamedBy(const std::string& path) {
  bool stream = false;
  return FollowLinks(path, &stream).string();
}

void MoveFileAtomically(const std::string& from, const std::string& path) {
  struct stat source {};
  if (::stat(from.c_str(), &source) != 0) {
    throw std::runtime_error(fmt::format("cannot move '{}' to '{}': {}", from, path, std::strerror(errno)));
  }
  if (!S_ISREG(source.st_mode)) {
    throw std::runtime_error(fmt::format("cannot move '{}' to '{}': it is not a regular file", from, path));
  }
  bool stream = false;
  const fs::path target = ResolveTarget(path, &stream);
  if (stream) {
    throw std::runtime_error(
        fmt::format("cannot move '{}' to '{}': that is not a regular file (a pipe or a device)", from, path));
  }
  struct stat existing {};
  if (::stat(target.c_str(), &existing) == 0 && S_ISREG(existing.st_mode)) {
    ::chmod(from.c_str(), existing.st_mode & 07777);  // as WriteFileAtomically: the replaced file's mode
  }
  SyncFile(from, path);
  if (std::rename(from.c_str(), target.c_str()) == 0) {
    SyncParent(target);
    return;
  }
  if (errno != EXDEV) {
    throw std::runtime_error(fmt::format("cannot move '{}' to '{}': {}", from, path, std::strerror(errno)));
  }
  // The link leads to another filesystem: a copy next to the target, renamed into place there.
  std::ifstream in(from, std::ios::binary);
  if (!in) throw std::runtime_error(fmt::format("cannot move '{}' to '{}': {}", from, path, std::strerror(errno)));
  WriteFileAtomically(path, [&](std::ostream& out) {
    // Inserting an empty stream buffer sets failbit: an empty file is copied by writing nothing.
    if (in.peek() != std::ifstream::traits_type::eof()) out << in.rdbuf();
  });
  std::remove(from.c_str());
}

}  // namespace kappa
