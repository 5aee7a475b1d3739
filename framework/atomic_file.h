#pragma once

#include <functional>
#include <ostream>
#include <string>

namespace kappa {

/// Writes a file so that it either appears whole or not at all: `write` fills a temporary of a fresh name
/// next to it ("<path>.tmp.<pid>.<k>", created exclusively: no file already there is touched; one killed
/// mid-write leaves it behind), with the mode of the file it replaces, flushed to the disk (fsync) and then
/// renamed to `path`, whose folder is flushed too: after a crash the file is the old one or the new one,
/// never an empty or a truncated one. A symlink is followed, dangling or not (the file it names is replaced
/// or created, the link kept). A FIFO, a device or an open file of the process (/dev/stdout, to a pipe or
/// redirected to a log) is written directly, as a stream: not atomically, a FIFO's open waits for a reader, and a reader that goes away
/// raises SIGPIPE, as for any program. A folder at `path` is refused. On any failure the temporary is
/// removed and std::runtime_error names the file.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write);

/// The file `path` names once its symlinks are followed, hop by hop, to a file that may not exist yet (a
/// dangling link): the one WriteFileAtomically and MoveFileAtomically write; `path` itself if it is no link.
/// Throws std::runtime_error naming `path` for a link that cannot be read or too many levels of links.
std::string FileNamedBy(const std::string& path);

/// Moves the regular file `from` to `path` as WriteFileAtomically writes one: through the symlinks at `path`
/// (the file they name is replaced or created, the links kept), with the mode of the file it replaces,
/// flushed to the disk, by a rename. Where the links lead to another filesystem it is copied into a
/// temporary next to the target, renamed into place there, and `from` is removed. A folder, a pipe or a
/// device at `path` is refused, as is a `from` that is not a regular file: std::runtime_error names both
/// paths, and `from` is left where it was.
void MoveFileAtomically(const std::string& from, const std::string& path);

}  // namespace kappa
