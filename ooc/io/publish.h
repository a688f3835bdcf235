// Outputs stay invisible until they are finished. A file or store is written under a partial
// name beside its final one and renamed onto it (atomically, durably) once complete, so that
// a process killed at any moment leaves either the complete output or none, never a half
// written one under the name a user or a script looks for. Partial names carry the writer's
// process id, so that two writers never share one and leftovers of dead writers can be told
// from outputs in progress.
#pragma once

#include <cstddef>
#include <string>

namespace meshpipe {

/// A fresh name beside `path` for writing it until it is complete:
/// "<dir>/<stem>.<tag>-<pid>-<n><ext>" for "<dir>/<stem><ext>" (the extension kept, so that
/// writers still know the format from the name).
/// @param tag  what the name is for ("partial" for outputs, "import-tmp" for scratch)
std::string partial_path(const std::string& path, const std::string& tag = "partial");

/// Renames the finished `partial` (a file or a directory) onto `path` and makes the rename
/// durable (fsync of the parent directory). `path` may exist if it is a file (replaced
/// atomically) or an empty directory.
/// @throws IoError if `path` is a non-empty directory or the rename fails (`partial` is left)
void publish(const std::string& partial, const std::string& path);

/// Removes what writers that no longer run left beside `path` under partial names (any tag).
/// @return number of files and directories removed
size_t remove_stale_partials(const std::string& path);

}  // namespace meshpipe
