#include "framework/atomic_file.h"

#include <fcntl.h>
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
  write(out);
  out.flush();
  if (!out) throw std::runtime_error(fmt::format("writing '{}' failed: {}", path, std::strerror(errno)));
}

// A temporary next to `target` that did not exist before (O_EXCL): a fixed "<path>.tmp" replaced, and then
// removed, a file of the user's of that name.
std::string CreateTemporary(const std::string& target, const std::string& path) {
  static std::atomic<unsigned long> counter{0};
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const std::string name = fmt::format("{}.tmp.{}.{}", target, ::getpid(), counter++);
    const int fd = ::open(name.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0) {
      ::close(fd);
      return name;
    }
    if (errno != EEXIST) throw std::runtime_error(fmt::format("cannot write '{}': {}", path, std::strerror(errno)));
  }
  throw std::runtime_error(fmt::format("cannot write '{}': no free temporary name next to it", path));
}

}  // namespace

void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write) {
  std::error_code ec;
  std::string target = path;
  if (fs::is_symlink(fs::symlink_status(path, ec))) {
    // The file the link names (which may not exist yet): replacing the link itself by a file lost it.
    target = fs::weakly_canonical(path, ec).string();
    if (ec) throw std::runtime_error(fmt::format("cannot write '{}': cannot follow the link: {}", path, ec.message()));
  }
  const fs::file_status status = fs::status(target, ec);
  if (fs::is_directory(status)) throw std::runtime_error(fmt::format("cannot write '{}': it is a folder", path));
  if (fs::exists(status) && !fs::is_regular_file(status)) {
    // A pipe, a device, a socket: a stream to write into, not a file to replace (renaming over it replaced
    // /dev/full, as root, with a regular file).
    std::ofstream out(target, std::ios::binary);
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
