#pragma once

#include <functional>
#include <ostream>
#include <string>

namespace kappa {

/// Writes a file so that it either appears whole or not at all: `write` fills a temporary of a fresh name
/// next to it ("<path>.tmp.<pid>.<k>", created exclusively: no file already there is touched), which is then
/// renamed to `path`. A symlink is followed (the file it names is replaced, the link kept). A FIFO, a
/// device or a socket at `path` (a pipe, /dev/stdout) is written directly, as a stream. A folder at `path`
/// is refused. On any failure the temporary is removed and std::runtime_error names the file.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write);

}  // namespace kappa
