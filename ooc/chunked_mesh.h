// ChunkedMesh: one API over a mesh made of chunks, whether a store of thousands of chunks paged
// under a memory budget, or a small mesh held in memory as a single chunk.
//
// Handles are (chunk, local index). Each vertex has one canonical handle, its owner copy's:
// every call returns canonical vertex handles, and iteration visits each vertex once. Faces
// live in one chunk only. Halfedges of faces are canonical; a chunk border halfedge (local
// boundary halfedge on a seam) is never returned: opposite_halfedge() crosses the seam to the
// neighbour's face halfedge instead. is_boundary() reports true mesh boundary only.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/halfedge_mesh.h"
#include "core/selection.h"
#include "ooc/chunk_cache.h"
#include "ooc/seam_index.h"
#include "ooc/store/chunk.h"
#include "ooc/store/manifest.h"

namespace meshpipe {

class ChunkedMesh {
 public:
  /// Open a store. `budget` (bytes, 0 = default_memory_budget()) is the memory of everything
  /// done on the mesh: the cache of its chunks and the working sets of the operations run on
  /// it (memory_budget()).
  static ChunkedMesh open(const std::string& store_path, uint64_t budget = 0);
  /// Read a file (PLY, OBJ, STL) into memory as a single chunk.
  static ChunkedMesh load(const std::string& file, const ReadOptions& options = {});
  /// Wrap an in-memory mesh as a single chunk (copied).
  static ChunkedMesh from_mesh(const HalfedgeMesh& mesh);

  /// An in-memory mesh lent to the chunked API without a copy: the mesh is moved into a
  /// one-chunk ChunkedMesh (O(1)) and moved back when the Borrowed object dies, with whatever
  /// the operations did to it. The mesh must not be used otherwise meanwhile.
  class Borrowed {
   public:
    explicit Borrowed(HalfedgeMesh& mesh);
    ~Borrowed();
    Borrowed(const Borrowed&) = delete;
    Borrowed& operator=(const Borrowed&) = delete;
    ChunkedMesh& operator*() { return *mesh_; }
    ChunkedMesh* operator->() { return mesh_.get(); }

   private:
    HalfedgeMesh& source_;
    std::unique_ptr<ChunkedMesh> mesh_;
  };

  ChunkedMesh(ChunkedMesh&&) noexcept;
  ChunkedMesh& operator=(ChunkedMesh&&) noexcept;
  ~ChunkedMesh();

  // ---------------------------------------------------------------- counts
  size_t n_chunks() const;
  uint64_t n_vertices() const;  ///< distinct vertices
  uint64_t n_faces() const;
  uint64_t n_edges() const;  ///< distinct edges
  uint64_t n_boundary_edges() const;
  bool is_store() const;             ///< backed by a store (else in memory)
  const Manifest* manifest() const;  ///< null for an in-memory mesh
  ChunkCache* cache();               ///< null for an in-memory mesh

  // ---------------------------------------------------------------- chunks
  /// A chunk held in memory while the Pin lives.
  class Pin {
   public:
    Pin() = default;
    const Chunk& operator*() const { return *chunk_; }
    const Chunk* operator->() const { return chunk_; }
    /// Mutable access (marks a stored chunk dirty).
    Chunk& mutable_chunk();

   private:
    friend class ChunkedMesh;
    ChunkCache::Pin pin_;
    const Chunk* chunk_ = nullptr;
    Chunk* memory_ = nullptr;  // set for an in-memory chunk
  };
  Pin pin(uint32_t chunk) const;
  /// The chunk of element `h` of kind `k`, pinned, after checking the handle (see traversal).
  Pin pin_element(Handle h, ElementKind k) const;

  /// Run `fn` on every chunk in parallel (run_parallel, ooc/exec.h), as many at once as the
  /// memory budget allows: each run leases its threads' working memory from memory_budget()
  /// (the cache gives it up meanwhile) and pins no more chunks than the cache holds.
  /// @param progress    fraction of chunks done; false cancels (throws Cancelled)
  /// @param task_bytes  working memory `fn` needs for one chunk besides the pinned chunk (the
  ///                    op's estimate for the largest chunk); 0 = none
  void for_each_chunk(const std::function<void(const Chunk&)>& fn, const ProgressFn& progress = {},
                      uint64_t task_bytes = 0) const;
  /// Same, with write access (chunks are marked dirty).
  void for_each_chunk_mut(const std::function<void(Chunk&)>& fn, const ProgressFn& progress = {},
                          uint64_t task_bytes = 0);

  /// The memory budget of everything done on this mesh: its cache (the budget's elastic
  /// lease) and every operation's working sets. A store's total is the `budget` of open(); an
  /// in-memory mesh's is default_memory_budget(), made on first use.
  MemoryBudget& memory_budget() const;
  /// The faces of the largest chunk (the unit of the ops' working-set estimates).
  uint64_t largest_chunk_faces() const;

  /// Write dirty chunks back and publish a new generation (stores only), then remove the files
  /// no generation needs any more (unless another process or ChunkedMesh has the store open:
  /// see Store). @throws IoError if another process writes the store (one writer at a time)
  void commit();

  // ---------------------------------------------------------------- levels of detail (stores)
  /// Keep the chunks as they are now as the next, coarser level of the store's LOD hierarchy
  /// (manifest().lod; see LodLevel): dirty chunks are written back and each chunk file gets a
  /// name of its own for the level, so later changes leave the level as it is. commit()
  /// publishes it.
  /// @param error                see LodLevel::error
  /// @param parent_of_previous  per chunk of the level kept before: its chunk now (empty for
  ///                             the first level)
  /// @param chunk_error         per chunk: the largest error of what made it from the level
  ///                             before (empty: 0); the level keeps the larger of this and its
  ///                             children's (LodLevel::chunk_error)
  /// @throws InvalidArgument for an in-memory mesh, or parents or errors that do not fit
  void keep_lod_level(double error, std::vector<uint32_t> parent_of_previous,
                      const std::vector<double>& chunk_error = {});
  /// Drop the kept levels of detail (their files go at the next collect_garbage()).
  void clear_lod();
  /// Chunk `index` of level `level` of the LOD hierarchy, read from its file.
  /// @throws InvalidArgument if there is no such level or chunk; CorruptError
  Chunk read_lod_chunk(uint32_t level, uint32_t index) const;

  // ---------------------------------------------------------------- seams and changes
  /// The seam index of the current connectivity, built on first use (one pass over the
  /// chunks) and kept until connectivity_changed(). Selections hold on to the index they were
  /// made with.
  std::shared_ptr<const SeamIndex> seam_index() const;
  /// Call after changing the connectivity or seam tables of chunks (deletion, simplification):
  /// drops the seam index and cached lookups, and recounts (an in-memory mesh recounts on
  /// demand anyway).
  void connectivity_changed();
  /// Changes at every connectivity_changed(): what holds handles or per-element data of the
  /// mesh (selections, iterators) compares it to know it still fits.
  uint64_t epoch() const;
  /// Set the exact counts after an operation that computed them (a store's manifest too).
  /// Replace the chunks by merged groups of consecutive chunks: group g holds chunks
  /// [first[g], first[g+1]) and becomes chunk g, built by `merge` from its members (read-only;
  /// the new chunk must have id g and its vertices' global ids). Groups are built in parallel
  /// in waves that fit the budget; a store writes them into its staged generation (commit()
  /// publishes) and pages through a fresh cache afterwards. Saved selections no longer fit
  /// and are dropped. Progress is reported, not cancellable. The new chunks' seam tables are
  /// what `merge` gave: rebuild them (match_seams) and set_counts() afterwards.
  /// @param first      G+1 ascending offsets, first[0] == 0, first[G] == n_chunks()
  /// @param partition  the partition tree of the new chunks (stores; may be empty)
  void regroup(const std::vector<uint32_t>& first,
               const std::function<Chunk(const std::vector<const Chunk*>&, uint32_t)>& merge,
               std::vector<PartitionNode> partition, const ProgressFn& progress = {});

  // ---------------------------------------------------------------- saved selections (stores)
  /// Save `sel` in the store under `name` (replacing one of that name); commit() publishes it.
  /// @throws InvalidArgument for an in-memory mesh or an empty name
  void save_selection(const std::string& name, const Selection& sel);
  /// The selection saved under `name`. @throws InvalidArgument if there is none (or for an
  /// in-memory mesh), FormatError if its file is damaged
  Selection load_selection(const std::string& name) const;
  /// Names of the saved selections.
  std::vector<std::string> saved_selections() const;
  /// Forget a saved selection (at the next commit); false if there was none.
  bool remove_saved_selection(const std::string& name);

  /// Record the user properties the chunks carry (a store's manifest; nothing in memory).
  void set_property_schemas(std::vector<PropertySchema> schemas);
  void set_counts(uint64_t vertices, uint64_t faces, uint64_t edges, uint64_t boundary_edges,
                  uint64_t seam_vertices);

  // ---------------------------------------------------------------- traversal
  // Every call below checks its handle: OutOfRange for the invalid handle or one that names no
  // element (a chunk or index beyond the mesh: a handle of another mesh, or of this one before
  // a deletion renumbered it), InvalidArgument for a deleted element.

  /// The canonical handle of a vertex copy.
  Vertex canonical(Vertex v) const;
  uint64_t global_id(Vertex v) const;
  Vec3 position(Vertex v) const;
  Halfedge next_halfedge(Halfedge h) const;
  Halfedge prev_halfedge(Halfedge h) const;
  /// Across seams: the neighbour chunk's face halfedge when `h` lies on a chunk border.
  Halfedge opposite_halfedge(Halfedge h) const;
  Vertex from_vertex(Halfedge h) const;
  Vertex to_vertex(Halfedge h) const;
  Face face(Halfedge h) const;
  Halfedge halfedge(Face f) const;
  /// An outgoing halfedge of the canonical copy (a true boundary one if there is one).
  Halfedge halfedge(Vertex v) const;
  std::vector<Vertex> vertices(Face f) const;
  /// Neighbour vertices, over all copies of `v` (each once).
  std::vector<Vertex> vertices(Vertex v) const;
  /// Faces around `v`, over all copies.
  std::vector<Face> faces(Vertex v) const;
  bool is_boundary(Vertex v) const;
  bool is_boundary(Halfedge h) const;
  bool is_boundary(Face f) const;

  /// Every canonical vertex / every face, chunk by chunk (loads chunks one after the other).
  void for_each_vertex(const std::function<void(Vertex)>& fn) const;
  void for_each_face(const std::function<void(Face)>& fn) const;

 private:
  /// body(c) for every chunk id through run_parallel, as for_each_chunk.
  void run_over_chunks(const std::function<void(uint32_t)>& body, const ProgressFn& progress,
                       uint64_t task_bytes) const;
  struct Impl;
  explicit ChunkedMesh(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace meshpipe
