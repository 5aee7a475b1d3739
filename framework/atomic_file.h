#pragma once

#include <functional>
#include <ostream>
#include <string>

namespace kappa {

/// Writes a file so that it either appears whole or not at all: `write` fills a temporary of a fresh name
/// next to it ("<path>.tmp.<pid>.<k>", created exclusively: no file already there is touched; one killed
/// mid-write leaves it behind), with the mode of the file it replaces, which is then renamed to `path`. A
/// symlink is followed, dangling or not (the file it names is replaced or created, the link kept). A FIFO,
/// a device or an open file of the process (/dev/stdout, to a pipe or redirected to a log) is written
/// directly, as a stream: not atomically, a FIFO's open waits for a reader, and a reader that goes away
/// raises SIGPIPE, as for any program. A folder at `path` is refused. On any failure the temporary is
/// removed and std::runtime_error names the file.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write);

}  // namespace kappa
