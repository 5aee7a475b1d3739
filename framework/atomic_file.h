#pragma once

#include <functional>
#include <ostream>
#include <string>

namespace kappa {

/// Writes a file so that it either appears whole or not at all: `write` fills "<path>.tmp", which is then
/// renamed to `path`. On any failure the temporary is removed and std::runtime_error names the file.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write);

}  // namespace kappa
