// Helpers shared by the ops tests: per-process temporary paths and the shared bunny.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

#include "ooc/import/importer.h"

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

/// A fresh store of `input` at `store` (replacing what is there) in chunks of about
/// `chunk_faces` faces, imported within 64 MiB; returns `store`.
inline std::string import_test_store(const std::string& input, const std::string& store,
                                     uint32_t chunk_faces) {
  std::filesystem::remove_all(store);
  ImportOptions o;
  o.chunk_faces = chunk_faces;
  o.memory_budget = 64 << 20;
  import_mesh(input, store, o);
  return store;
}

}  // namespace meshpipe::test
