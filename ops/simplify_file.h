// Simplification of files and stores by name, within a memory budget for the whole run: what
// `meshpipe simplify IN OUT` and Python's MeshSimplification.simplify_file do.
//
// The output appears only when it is complete (ooc/io/publish.h): a store is simplified in a
// partial copy beside OUT and renamed onto OUT after its commit, a file is written under a
// partial name; a failed, cancelled or killed run leaves no OUT.
#pragma once

#include <cstdint>
#include <string>

#include "ops/simplify.h"

namespace meshpipe {

/// Options of simplify_file().
struct SimplifyFileOptions {
  /// Targets, guards, cost, levels of detail and progress of the simplification itself.
  SimplifyOptions simplify;
  /// Peak memory of the whole run in bytes (0 = default_memory_budget()).
  uint64_t memory_budget = 0;
  /// Directory for the temporary store of a file too big to simplify in memory (empty = the
  /// directory of OUT).
  std::string tmp_dir;
  /// Progress of the import and export around an out-of-core file simplification (may be
  /// empty; false cancels).
  ProgressFn import_progress, export_progress;
};

/// What simplify_file() did.
struct SimplifyFileResult {
  SimplifyResult simplify;
  /// A file simplified out of core (imported into `via`, simplified, exported, removed).
  bool out_of_core = false;
  std::string via;
  /// The input's face count as estimated before choosing (exact where the header says it).
  uint64_t estimated_faces = 0;
};

/// Simplify IN into OUT: two stores (IN's committed generation is copied, hard links where
/// the file system allows), or two mesh files. A file is simplified in memory when it and the
/// engine's working set fit the budget, else out of core through a temporary store (import,
/// simplify, export, each within the budget).
/// @param in   a store directory or a .ply/.obj/.stl file
/// @param out  a new store name (for a store IN) or a mesh file name (for a file IN)
/// @throws InvalidArgument if IN and OUT are not both stores or both files, OUT is a store
///         that exists, or keep_levels is asked of files; the errors of the steps otherwise
SimplifyFileResult simplify_file(const std::string& in, const std::string& out,
                                 const SimplifyFileOptions& options = {});

/// Simplify the store at `path` in place and commit it, within `memory_budget` bytes for the
/// whole run (0 = default_memory_budget()): the store is opened with that budget, which the
/// chunk cache and the passes' working sets share (see MemoryBudget, simplify()).
SimplifyResult simplify_store(const std::string& path, uint64_t memory_budget,
                              const SimplifyOptions& options);

}  // namespace meshpipe
