// Helpers shared by the ops tests: per-process temporary paths and the shared bunny.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace meshpipe::test {

/// A path in the temporary folder, unique to this process and `tag`.
inline std::string temp_path(const std::string& tag, const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("mp_" + tag + "_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

/// The Stanford bunny of ../shared/data (tests skip when it is missing).
inline std::string bunny_path() {
  return std::string(MESHPIPE_SHARED_DATA) + "/bunny.obj";
}

}  // namespace meshpipe::test
