// The on-disk store (`name.mps/`): manifest.json + chunks/*.bin, copy-on-write generations.
//
// Chunk files are immutable: a changed chunk is written to a new file named for the next
// generation. commit() makes the staged manifest the current one atomically (write a
// temporary manifest, fsync, rename over manifest.json, fsync the directory): a crash at any
// moment leaves the last committed generation readable. collect_garbage() removes files that
// the current manifest does not reference.
//
// Processes share a store through two advisory locks (flock on writer.lock and readers.lock
// in the store directory): any number of Stores may read it, one may write it. The writer
// lock is taken by the first write (write_chunk, write_selection, keep_level_files, commit,
// collect_garbage) and held until commit() (or until the Store is destroyed); a second writer
// meanwhile gets an IoError naming the process that writes, and so does a writer whose store
// on disk has moved past the generation it has (another writer committed since). Readers keep
// reading the generation they opened while a writer commits: files of older generations are
// collected only when no other Store has the store open.
#pragma once

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "ooc/store/chunk.h"
#include "ooc/store/manifest.h"

namespace meshpipe {

class Store {
 public:
  /// Create a new, empty store directory (generation 0, no chunks, nothing committed yet).
  /// Writes the empty generation-0 manifest.json and chunks/, so the store can be opened.
  /// @param path  a directory that does not exist yet, or an empty one
  /// @throws IoError if `path` exists and is not an empty directory, or cannot be created
  static Store create(const std::string& path);
  /// Open an existing store for reading (and writing, see the locks above): reads and checks
  /// manifest.json. Leftover temporaries of a crashed writer (*.tmp) are ignored
  /// (collect_garbage() removes them).
  /// @throws IoError (missing), FormatError (bad or newer manifest)
  static Store open(const std::string& path);

  Store(Store&&) noexcept;
  Store& operator=(Store&&) noexcept;
  ~Store();

  const std::string& path() const;
  /// The manifest of the last committed generation (or of the staged one after changes).
  /// This is the staged manifest: equal to the committed one until something is written.
  /// Not synchronized with concurrent write_chunk() calls.
  const Manifest& manifest() const;
  /// The manifest that the next commit() will publish; edit counts/metadata here.
  Manifest& staged();

  /// Read and decode chunk `id` of the staged manifest. Thread-safe. Every section's checksum
  /// is checked, and the file's size and whole-file checksum against the manifest entry.
  /// @throws InvalidArgument if the manifest has no chunk `id`
  /// @throws CorruptError naming file, chunk and section on a checksum mismatch or truncation
  ///         (section "header", "directory", "footer" for those parts, "file" for a missing
  ///         or unreadable file or a file that is not the one the manifest names)
  Chunk read_chunk(uint32_t id) const;
  /// Encode `chunk` into a new immutable file (fsynced) and point the staged manifest's entry
  /// for chunk.id at it (the entry's counts and bounds are recomputed). Thread-safe for
  /// different chunks; the file is chunks/c<id, 6 digits>_g<committed generation + 1>.bin,
  /// written to a temporary, fsynced, renamed into place, and the directory fsynced. The
  /// manifest's chunk list grows to chunk.id + 1 entries if needed.
  /// @param chunk  chunk.global_ids must have one id per vertex
  /// @throws InvalidArgument if the chunk mesh has garbage (collect it first), or a property
  ///         has a type the store cannot hold; IoError if the file cannot be written
  ChunkInfo write_chunk(const Chunk& chunk);
  /// Save a selection under `name` in the staged generation (replacing one of that name): its
  /// bytes go to a new immutable file (fsynced), the manifest entry is staged; commit()
  /// publishes it. @param bytes  ChunkedBitset::serialize() of the selection
  /// @throws InvalidArgument for an empty name; IoError if the file cannot be written
  SavedSelection write_selection(const std::string& name, ElementKind kind,
                                 const std::vector<uint8_t>& bytes);
  /// The bytes of the saved selection `name` of the staged manifest, checked against the
  /// manifest's size and checksum. @throws InvalidArgument if there is none of that name;
  /// FormatError naming the file and "selection '<name>'" on a missing file or a mismatch
  std::vector<uint8_t> read_selection(const std::string& name, ElementKind* kind) const;
  /// Drop the saved selection `name` from the staged manifest; false if there was none.
  bool remove_selection(const std::string& name);

  /// Keep the staged chunks' files as level `level` of the level-of-detail hierarchy: each
  /// file gets a second name of its own, chunks/l<level>_c<id>_g<generation + 1>.bin (a hard
  /// link, or a copy where links are not possible), which later writes of the chunk do not
  /// touch. Returns the chunks' entries under those names (the caller puts them in
  /// staged().lod). Call it when no write_chunk() is running.
  /// @throws IoError if a file cannot be linked or copied
  std::vector<ChunkInfo> keep_level_files(uint32_t level);
  /// Read and decode chunk `index` of level `level` of the staged manifest's LOD hierarchy,
  /// checked as read_chunk() checks.
  /// @throws InvalidArgument if there is no such level or chunk; CorruptError as read_chunk()
  Chunk read_level_chunk(uint32_t level, uint32_t index) const;

  /// Publish the staged manifest as generation + 1, with its vertex, face, edge and boundary
  /// edge counts set to the sums of its chunk entries, atomically and durably (a temporary
  /// manifest.json.<pid>.<n>.tmp, fsync, rename over manifest.json, fsync the directory). Call
  /// it when no write_chunk() is running. @throws IoError (the committed generation is then
  /// unchanged), also when another Store writes the store
  void commit();
  /// Remove chunk files and temporaries not referenced by the committed manifest (its chunks,
  /// selections and levels of detail). Files the staged manifest references (written but not
  /// committed yet) are kept, and so are all files while another Store (of any process) has
  /// the store open: it may be reading an older generation (temporaries of dead writers go
  /// anyway). Call it when no write_chunk() is running: in-flight temporaries would be
  /// removed. @return number of files removed
  size_t collect_garbage();

 private:
  struct Impl;
  explicit Store(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// Copy the committed generation of the store `from` (its chunks, saved selections and
/// manifest; not its levels of detail) to a new store directory `to`. Chunk files are
/// immutable, so they are hard-linked where the file system allows it, copied otherwise.
/// @throws InvalidArgument if `to` exists; IoError if a file cannot be linked or copied
void clone_store(const std::string& from, const std::string& to);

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
