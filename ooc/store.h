// The on-disk store (`name.mps/`): manifest.json + chunks/*.bin, copy-on-write generations.
//
// Chunk files are immutable: a changed chunk is written to a new file named for the next
// generation. commit() makes the staged manifest the current one atomically (write
// manifest.json.tmp, fsync, rename over manifest.json, fsync the directory): a crash at any
// moment leaves the last committed generation readable. collect_garbage() removes files that
// the current manifest does not reference.
#pragma once

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "ooc/chunk.h"
#include "ooc/manifest.h"

namespace meshpipe {

/// A corrupt or unreadable part of a store: names the file, the chunk and the section.
class CorruptError : public FormatError {
 public:
  CorruptError(const std::string& file, uint32_t chunk, const std::string& section,
               const std::string& what)
      : FormatError(file, "chunk " + std::to_string(chunk) + " section '" + section + "'", what),
        chunk_(chunk),
        section_(section),
        detail_(what) {}
  uint32_t chunk() const { return chunk_; }
  const std::string& section() const { return section_; }
  /// What is wrong, without file, chunk and section.
  const std::string& detail() const { return detail_; }

 private:
  uint32_t chunk_;
  std::string section_;
  std::string detail_;
};

class Store {
 public:
  /// Create a new, empty store directory (generation 0, no chunks, nothing committed yet).
  /// @throws IoError if `path` exists and is not an empty directory, or cannot be created
  static Store create(const std::string& path);
  /// Open an existing store: reads and checks manifest.json.
  /// @throws IoError (missing), FormatError (bad or newer manifest)
  static Store open(const std::string& path);

  Store(Store&&) noexcept;
  Store& operator=(Store&&) noexcept;
  ~Store();

  const std::string& path() const;
  /// The manifest of the last committed generation (or of the staged one after changes).
  const Manifest& manifest() const;
  /// The manifest that the next commit() will publish; edit counts/metadata here.
  Manifest& staged();

  /// Read and decode chunk `id` of the staged manifest. Thread-safe.
  /// @throws CorruptError naming file, chunk and section on a checksum mismatch or truncation
  Chunk read_chunk(uint32_t id) const;
  /// Encode `chunk` into a new immutable file (fsynced) and point the staged manifest's entry
  /// for chunk.id at it (the entry's counts and bounds are recomputed). Thread-safe.
  /// @throws InvalidArgument if the chunk mesh has garbage (collect it first)
  ChunkInfo write_chunk(const Chunk& chunk);
  /// Publish the staged manifest as generation + 1, atomically and durably.
  void commit();
  /// Remove chunk files and temporaries not referenced by the committed manifest.
  /// @return number of files removed
  size_t collect_garbage();

 private:
  struct Impl;
  explicit Store(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// What verify_store() found.
struct VerifyReport {
  uint64_t chunks_checked = 0;
  uint64_t bytes_checked = 0;
  std::vector<std::string> problems;  ///< one line each: "chunk 12 section 'positions': ..."
  bool ok() const { return problems.empty(); }
};

/// Check every checksum, each chunk's topology and that the seam tables of neighbouring chunks
/// agree in both directions (vertex copies, owners, border twins).
/// @param progress  may be empty; false cancels (throws Cancelled)
VerifyReport verify_store(const std::string& path, const ProgressFn& progress = {});

}  // namespace meshpipe
