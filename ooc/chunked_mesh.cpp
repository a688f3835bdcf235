#include "ooc/chunked_mesh.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <thread>
#include <unordered_map>

#include "core/memory.h"
#include "ooc/exec.h"
#include "ooc/io/mesh_io.h"
#include "ooc/store/store.h"

namespace meshpipe {

struct ChunkedMesh::Impl {
  mutable std::mutex budget_mutex;
  mutable std::unique_ptr<MemoryBudget> budget;  // (a store's at open, else made on first use)
  std::unique_ptr<Store> store;
  std::unique_ptr<ChunkCache> cache;
  std::vector<std::unique_ptr<Chunk>> memory;
  uint64_t n_vertices = 0, n_faces = 0, n_edges = 0, n_boundary_edges = 0;
  // In-memory meshes can be edited through their chunk: counted on demand, from the chunk.
  bool live_counts = false;
  std::atomic<uint64_t> epoch{0};
  mutable std::mutex seam_index_mutex;
  mutable std::shared_ptr<const SeamIndex> seam_index;
  // chunk -> its seam vertices sorted by global id (for finding a copy by global id)
  mutable std::mutex index_mutex;
  mutable std::unordered_map<uint32_t, std::vector<std::pair<uint64_t, uint32_t>>> by_global;

  /// A new cache for the store, its budget the elastic share of `budget`.
  void make_cache() {
    cache = std::make_unique<ChunkCache>(*store, budget->elastic_share());
    budget->set_elastic([c = cache.get()](uint64_t share) { c->set_budget(share); });
  }
  void drop_cache() {
    budget->clear_elastic();
    cache.reset();
  }
  ~Impl() {
    if (budget) budget->clear_elastic();  // before the cache goes
  }
};

ChunkedMesh::ChunkedMesh(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ChunkedMesh::ChunkedMesh(ChunkedMesh&&) noexcept = default;
ChunkedMesh& ChunkedMesh::operator=(ChunkedMesh&&) noexcept = default;
ChunkedMesh::~ChunkedMesh() = default;

ChunkedMesh ChunkedMesh::open(const std::string& store_path, uint64_t budget) {
  auto impl = std::make_unique<Impl>();
  impl->store = std::make_unique<Store>(Store::open(store_path));
  impl->budget = std::make_unique<MemoryBudget>(budget);
  impl->make_cache();
  const Manifest& m = impl->store->manifest();
  // The counts answer n_vertices() and the others without reading a chunk: they must not
  // contradict the chunk entries (verify_store() checks the entries against the chunks).
  uint64_t v = 0, f = 0, e = 0, b = 0;
  for (const ChunkInfo& c : m.chunks)
    v += c.owned_vertices, f += c.faces, e += c.owned_edges, b += c.boundary_edges;
  auto total = [&](const char* what, uint64_t said, uint64_t sum) {
    if (said != sum)
      throw FormatError(store_path + "/manifest.json", "",
                        std::string("'") + what + "' is " + std::to_string(said) +
                            " but the chunks listed have " + std::to_string(sum) +
                            " (the manifest was changed by hand, or is damaged)");
  };
  total("vertices", m.vertices, v);
  total("faces", m.faces, f);
  total("edges", m.edges, e);
  total("boundary_edges", m.boundary_edges, b);
  impl->n_vertices = m.vertices;
  impl->n_faces = m.faces;
  impl->n_edges = m.edges;
  impl->n_boundary_edges = m.boundary_edges;
  return ChunkedMesh(std::move(impl));
}

ChunkedMesh ChunkedMesh::from_mesh(const HalfedgeMesh& mesh) {
  auto impl = std::make_unique<Impl>();
  auto c = std::make_unique<Chunk>(0);
  c->mesh = mesh;
  if (c->mesh.has_garbage()) c->mesh.garbage_collection();
  c->global_ids.resize(c->mesh.vertices_size());
  for (uint32_t i = 0; i < c->global_ids.size(); ++i) c->global_ids[i] = i;
  impl->live_counts = true;
  impl->memory.push_back(std::move(c));
  return ChunkedMesh(std::move(impl));
}

ChunkedMesh::Borrowed::Borrowed(HalfedgeMesh& mesh) : source_(mesh) {
  auto impl = std::make_unique<Impl>();
  auto c = std::make_unique<Chunk>(mesh.chunk_id());
  c->mesh = std::move(mesh);
  mesh = HalfedgeMesh(c->id);
  c->global_ids.resize(c->mesh.vertices_size());
  for (uint32_t i = 0; i < c->global_ids.size(); ++i) c->global_ids[i] = i;
  impl->live_counts = true;
  impl->memory.push_back(std::move(c));
  mesh_.reset(new ChunkedMesh(std::move(impl)));
}

ChunkedMesh::Borrowed::~Borrowed() {
  source_ = std::move(mesh_->impl_->memory[0]->mesh);
}

ChunkedMesh ChunkedMesh::load(const std::string& file, const ReadOptions& options) {
  LoadResult r = load_mesh(file, options);
  ChunkedMesh m = from_mesh(r.mesh);
  // Copies made by a non-manifold split get ids beyond the file's vertices.
  auto& c = *m.impl_->memory[0];
  for (uint32_t i = static_cast<uint32_t>(r.build.input_vertices); i < c.global_ids.size(); ++i)
    c.global_ids[i] = local_global_id(0, i);
  return m;
}

size_t ChunkedMesh::n_chunks() const {
  return impl_->store ? impl_->store->manifest().chunks.size() : impl_->memory.size();
}
namespace {
/// Counts of an in-memory mesh of one or more chunks (seams respected).
void count_memory(const std::vector<std::unique_ptr<Chunk>>& chunks, uint64_t& v, uint64_t& f,
                  uint64_t& e, uint64_t& b) {
  v = f = e = b = 0;
  for (auto& c : chunks) {
    const HalfedgeMesh& m = c->mesh;
    for (Vertex x : m.vertices()) v += c->owns(x);
    f += m.n_faces();
    for (Edge x : m.edges()) {
      const uint32_t h0 = x.idx() << 1;
      const int64_t b0 = c->seams.find_border(h0), b1 = c->seams.find_border(h0 | 1u);
      const int64_t bb = b0 >= 0 ? b0 : b1;
      if (bb >= 0) {
        e += c->seams.twin_chunk[bb] > c->id;  // counted in the lower chunk
      } else {
        ++e;
        b += m.is_boundary(x);
      }
    }
  }
}
}  // namespace

uint64_t ChunkedMesh::n_vertices() const {
  if (impl_->live_counts) {
    uint64_t v, f, e, b;
    count_memory(impl_->memory, v, f, e, b);
    return v;
  }
  return impl_->n_vertices;
}
uint64_t ChunkedMesh::n_faces() const {
  if (impl_->live_counts) {
    uint64_t f = 0;
    for (auto& c : impl_->memory) f += c->mesh.n_faces();
    return f;
  }
  return impl_->n_faces;
}
uint64_t ChunkedMesh::n_edges() const {
  if (impl_->live_counts) {
    uint64_t v, f, e, b;
    count_memory(impl_->memory, v, f, e, b);
    return e;
  }
  return impl_->n_edges;
}
uint64_t ChunkedMesh::n_boundary_edges() const {
  if (impl_->live_counts) {
    uint64_t v, f, e, b;
    count_memory(impl_->memory, v, f, e, b);
    return b;
  }
  return impl_->n_boundary_edges;
}

std::shared_ptr<const SeamIndex> ChunkedMesh::seam_index() const {
  std::lock_guard<std::mutex> lock(impl_->seam_index_mutex);
  if (!impl_->seam_index) {
    auto ix = std::make_shared<SeamIndex>(SeamIndex::build(
        static_cast<uint32_t>(n_chunks()),
        [this](const std::function<void(const Chunk&)>& fn) { for_each_chunk(fn); },
        impl_->store ? "store" : "mesh"));
    impl_->seam_index = std::move(ix);
  }
  return impl_->seam_index;
}

uint64_t ChunkedMesh::epoch() const {
  return impl_->epoch.load();
}

void ChunkedMesh::connectivity_changed() {
  ++impl_->epoch;
  {
    std::lock_guard<std::mutex> lock(impl_->seam_index_mutex);
    impl_->seam_index.reset();
  }
  std::lock_guard<std::mutex> lock(impl_->index_mutex);
  impl_->by_global.clear();
}

void ChunkedMesh::regroup(
    const std::vector<uint32_t>& first,
    const std::function<Chunk(const std::vector<const Chunk*>&, uint32_t)>& merge,
    std::vector<PartitionNode> partition, const ProgressFn& progress) {
  const uint32_t L = static_cast<uint32_t>(n_chunks());
  if (first.size() < 2 || first.front() != 0 || first.back() != L ||
      !std::is_sorted(first.begin(), first.end()))
    throw InvalidArgument("regroup: groups must cover the chunks in order");
  const uint32_t G = static_cast<uint32_t>(first.size() - 1);
  for (uint32_t g = 0; g < G; ++g)
    if (first[g + 1] <= first[g]) throw InvalidArgument("regroup: an empty group");
  auto build = [&](uint32_t g, const std::function<Chunk(uint32_t)>& get) {
    std::vector<Chunk> held(first[g + 1] - first[g]);  // read (decoded) in parallel
    tbb::parallel_for(first[g], first[g + 1], [&](uint32_t c) { held[c - first[g]] = get(c); });
    std::vector<const Chunk*> ptrs;
    for (auto& c : held) ptrs.push_back(&c);
    Chunk out = merge(ptrs, g);
    if (out.id != g) throw InvalidArgument("regroup: merge must give the new chunk id");
    return out;
  };
  if (!impl_->store) {
    std::vector<std::unique_ptr<Chunk>> next(G);
    tbb::parallel_for(uint32_t(0), G, [&](uint32_t g) {
      next[g] = std::make_unique<Chunk>(build(g, [&](uint32_t c) { return *impl_->memory[c]; }));
    });
    impl_->memory = std::move(next);
    connectivity_changed();
    if (progress) progress(1.0);
    return;
  }
  // Store: write back what is dirty, then build waves of groups from the chunk files (reads
  // of wave w only touch old chunks >= its first group id, which earlier waves never
  // overwrote: new chunk g replaces old chunk g and old chunks of group g have ids >= g).
  impl_->cache->flush();
  Store& st = *impl_->store;
  std::vector<uint64_t> raw(L);
  for (uint32_t c = 0; c < L; ++c)
    raw[c] = std::max<uint64_t>(1, st.manifest().chunks[c].raw_bytes);
  impl_->drop_cache();  // nothing may be cached from the old layout
  // (and its memory handed back before the waves take theirs, and each wave's after it:
  // freed memory stays with malloc otherwise, over the budget)
  release_free_memory();
  // the waves' memory: the work share of the budget (the cache's is free meanwhile)
  MemoryBudget::Lease lease =
      impl_->budget->lease_up_to("regroup", impl_->budget->work_available());
  const int hw = max_threads();
  for (uint32_t a = 0; a < G;) {
    // a wave: as many groups as fit the lease (decoded chunks take ~2x raw, the merged one as
    // much again), at least one
    uint32_t b = a;
    uint64_t bytes = 0;
    while (b < G) {
      uint64_t gb = 0;
      for (uint32_t c = first[b]; c < first[b + 1]; ++c) gb += 4 * raw[c];
      if (b > a && bytes + gb > lease.bytes()) break;
      bytes += gb;
      ++b;
    }
    std::vector<Chunk> wave(b - a);
    tbb::task_arena arena(hw);
    arena.execute([&] {
      tbb::parallel_for(a, b, [&](uint32_t g) {
        wave[g - a] = build(g, [&](uint32_t c) { return st.read_chunk(c); });
      });
    });
    tbb::parallel_for(a, b, [&](uint32_t g) { st.write_chunk(wave[g - a]); });
    wave.clear();
    release_free_memory();
    a = b;
    // not cancellable: a half-regrouped staged generation could not be used
    if (progress) progress(double(a) / G);
  }
  Manifest& m = st.staged();
  m.chunks.resize(G);
  m.partition = std::move(partition);
  m.selections.clear();
  lease.release();
  impl_->make_cache();
  connectivity_changed();
}

namespace {
Store& store_of(const std::unique_ptr<Store>& s, const char* what) {
  if (!s)
    throw InvalidArgument(std::string(what) +
                          ": an in-memory mesh has no store to keep "
                          "selections in (Selection.save(path) writes a file)");
  return *s;
}
}  // namespace

void ChunkedMesh::save_selection(const std::string& name, const Selection& sel) {
  store_of(impl_->store, "save_selection")
      .write_selection(name, sel.kind(), sel.bits().serialize());
}

Selection ChunkedMesh::load_selection(const std::string& name) const {
  Store& st = store_of(impl_->store, "load_selection");
  ElementKind kind;
  std::vector<uint8_t> bytes = st.read_selection(name, &kind);
  return Selection(kind, ChunkedBitset::parse(bytes, st.path() + " selection '" + name + "'"));
}

std::vector<std::string> ChunkedMesh::saved_selections() const {
  std::vector<std::string> out;
  if (impl_->store)
    for (auto& s : impl_->store->manifest().selections) out.push_back(s.name);
  return out;
}

bool ChunkedMesh::remove_saved_selection(const std::string& name) {
  return store_of(impl_->store, "remove_selection").remove_selection(name);
}

void ChunkedMesh::set_property_schemas(std::vector<PropertySchema> schemas) {
  if (impl_->store) impl_->store->staged().properties = std::move(schemas);
}

void ChunkedMesh::set_counts(uint64_t vertices, uint64_t faces, uint64_t edges,
                             uint64_t boundary_edges, uint64_t seam_vertices) {
  impl_->n_vertices = vertices;
  impl_->n_faces = faces;
  impl_->n_edges = edges;
  impl_->n_boundary_edges = boundary_edges;
  if (impl_->store) {
    Manifest& m = impl_->store->staged();
    m.vertices = vertices;
    m.faces = faces;
    m.edges = edges;
    m.boundary_edges = boundary_edges;
    m.seam_vertices = seam_vertices;
  }
}
bool ChunkedMesh::is_store() const {
  return impl_->store != nullptr;
}
const Manifest* ChunkedMesh::manifest() const {
  return impl_->store ? &impl_->store->manifest() : nullptr;
}
ChunkCache* ChunkedMesh::cache() {
  return impl_->cache.get();
}

Chunk& ChunkedMesh::Pin::mutable_chunk() {
  if (memory_) return *memory_;
  return pin_.mutable_chunk();
}

ChunkedMesh::Pin ChunkedMesh::pin(uint32_t chunk) const {
  Pin p;
  if (impl_->cache) {
    p.pin_ = impl_->cache->pin(chunk);
    p.chunk_ = &*p.pin_;
  } else {
    if (chunk >= impl_->memory.size())
      throw InvalidArgument("chunk " + std::to_string(chunk) + " does not exist");
    p.memory_ = impl_->memory[chunk].get();
    p.chunk_ = p.memory_;
  }
  return p;
}

namespace {
/// Chunks a parallel run may pin at once: a run may hold up to three pins per thread (its
/// chunk and neighbours it looks up), decoded chunks taking about twice their raw bytes.
int chunk_concurrency(const ChunkedMesh& m, ChunkCache* cache) {
  if (!cache || !m.manifest() || m.manifest()->chunks.empty()) return 0;
  uint64_t biggest = 1;
  for (auto& c : m.manifest()->chunks) biggest = std::max<uint64_t>(biggest, c.raw_bytes);
  return static_cast<int>(std::clamp<uint64_t>(cache->budget() / (6 * biggest), 1, 1 << 20));
}
}  // namespace

MemoryBudget& ChunkedMesh::memory_budget() const {
  std::lock_guard<std::mutex> lock(impl_->budget_mutex);
  if (!impl_->budget) impl_->budget = std::make_unique<MemoryBudget>();
  return *impl_->budget;
}

uint64_t ChunkedMesh::largest_chunk_faces() const {
  uint64_t biggest = 0;
  if (impl_->store) {
    for (const ChunkInfo& c : impl_->store->manifest().chunks) biggest = std::max(biggest, c.faces);
  } else {
    for (const auto& c : impl_->memory) biggest = std::max<uint64_t>(biggest, c->mesh.n_faces());
  }
  return biggest;
}

void ChunkedMesh::run_over_chunks(const std::function<void(uint32_t)>& body,
                                  const ProgressFn& progress, uint64_t task_bytes) const {
  ParallelOptions o;
  o.task_bytes = task_bytes;
  o.thread_cap = [this] { return chunk_concurrency(*this, impl_->cache.get()); };
  o.progress = progress;
  run_parallel(impl_->store ? &memory_budget() : nullptr, "chunks",
               static_cast<uint32_t>(n_chunks()), body, o);
}

void ChunkedMesh::for_each_chunk(const std::function<void(const Chunk&)>& fn,
                                 const ProgressFn& progress, uint64_t task_bytes) const {
  run_over_chunks([&](uint32_t c) { fn(*pin(c)); }, progress, task_bytes);
}

void ChunkedMesh::for_each_chunk_mut(const std::function<void(Chunk&)>& fn,
                                     const ProgressFn& progress, uint64_t task_bytes) {
  run_over_chunks(
      [&](uint32_t c) {
        Pin p = pin(c);
        fn(p.mutable_chunk());
      },
      progress, task_bytes);
}

void ChunkedMesh::commit() {
  if (!impl_->store) throw InvalidArgument("commit: this mesh is not backed by a store");
  impl_->cache->flush();
  impl_->store->commit();
  // The generation before is no longer needed here (every chunk's current file is referenced);
  // its files stay while another Store has the store open.
  impl_->store->collect_garbage();
}

void ChunkedMesh::keep_lod_level(double error, std::vector<uint32_t> parent_of_previous,
                                 const std::vector<double>& chunk_error) {
  if (!impl_->store)
    throw InvalidArgument("keep_lod_level: an in-memory mesh has no store to keep levels in");
  Store& st = *impl_->store;
  std::vector<LodLevel>& lod = st.staged().lod;
  const uint32_t n = static_cast<uint32_t>(n_chunks());
  if (lod.empty() != parent_of_previous.empty() ||
      (!lod.empty() && parent_of_previous.size() != lod.back().chunks.size()))
    throw InvalidArgument("keep_lod_level: " + std::to_string(parent_of_previous.size()) +
                          " parents for a previous level of " +
                          std::to_string(lod.empty() ? 0 : lod.back().chunks.size()) + " chunks");
  for (uint32_t p : parent_of_previous)
    if (p >= n)
      throw InvalidArgument("keep_lod_level: parent " + std::to_string(p) + " of " +
                            std::to_string(n) + " chunks");
  if (!chunk_error.empty() && chunk_error.size() != n)
    throw InvalidArgument("keep_lod_level: " + std::to_string(chunk_error.size()) + " errors for " +
                          std::to_string(n) + " chunks");
  impl_->cache->flush();
  LodLevel level;
  level.chunk_error.assign(n, 0.0);
  for (uint32_t c = 0; c < chunk_error.size(); ++c) level.chunk_error[c] = chunk_error[c];
  if (!lod.empty())
    for (size_t c = 0; c < parent_of_previous.size(); ++c)
      level.chunk_error[parent_of_previous[c]] =
          std::max(level.chunk_error[parent_of_previous[c]], lod.back().chunk_error[c]);
  level.faces = n_faces();
  level.vertices = n_vertices();
  level.error = error;
  level.chunks = st.keep_level_files(static_cast<uint32_t>(lod.size()));
  if (!lod.empty()) lod.back().parent = std::move(parent_of_previous);
  lod.push_back(std::move(level));
}

void ChunkedMesh::clear_lod() {
  if (impl_->store) impl_->store->staged().lod.clear();
}

Chunk ChunkedMesh::read_lod_chunk(uint32_t level, uint32_t index) const {
  if (!impl_->store)
    throw InvalidArgument("read_lod_chunk: an in-memory mesh has no levels of detail");
  Chunk c = impl_->store->read_level_chunk(level, index);
  // (an operation's working properties, "meshpipe:...", may ride along in a level's files)
  std::vector<std::string> working;
  for (const auto& a : c.mesh.vertex_property_container().arrays())
    if (a->name().compare(0, 9, "meshpipe:") == 0) working.push_back(a->name());
  for (const std::string& n : working) c.mesh.remove_vertex_property(n);
  return c;
}

// ------------------------------------------------------------------ traversal

namespace {
/// Local index of the copy of global vertex `g` in `chunk`, or invalid.
uint32_t find_copy(const Chunk& chunk, const std::vector<std::pair<uint64_t, uint32_t>>& sorted,
                   uint64_t g) {
  (void)chunk;
  auto it = std::lower_bound(sorted.begin(), sorted.end(), std::make_pair(g, uint32_t(0)));
  return (it != sorted.end() && it->first == g) ? it->second : Handle::kInvalidIndex;
}
}  // namespace

namespace {
const char* kind_title(ElementKind k) {
  static const char* n[] = {"Vertex", "Halfedge", "Edge", "Face"};
  return n[int(k)];
}
const char* kind_plural(ElementKind k) {
  static const char* n[] = {"vertices", "halfedges", "edges", "faces"};
  return n[int(k)];
}
std::string handle_text(Handle h, ElementKind k) {
  return std::string(kind_title(k)) + "(" + std::to_string(h.chunk()) + ":" +
         (h.is_valid() ? std::to_string(h.idx()) : std::string("-1")) + ")";
}
}  // namespace

ChunkedMesh::Pin ChunkedMesh::pin_element(Handle h, ElementKind k) const {
  if (!h.is_valid()) throw OutOfRange(handle_text(h, k) + " is the invalid handle");
  if (h.chunk() >= n_chunks())
    throw OutOfRange(handle_text(h, k) + " is not an element of this mesh: it has " +
                     std::to_string(n_chunks()) + " chunks");
  Pin p = pin(h.chunk());
  const HalfedgeMesh& m = p->mesh;
  const size_t n = k == ElementKind::Vertex     ? m.vertices_size()
                   : k == ElementKind::Halfedge ? m.halfedges_size()
                   : k == ElementKind::Edge     ? m.edges_size()
                                                : m.faces_size();
  if (h.idx() >= n)
    throw OutOfRange(handle_text(h, k) + " is not an element of this mesh: chunk " +
                     std::to_string(h.chunk()) + " has " + std::to_string(n) + " " +
                     kind_plural(k));
  const bool deleted = k == ElementKind::Vertex     ? m.is_deleted(Vertex(h.id()))
                       : k == ElementKind::Face     ? m.is_deleted(Face(h.id()))
                       : k == ElementKind::Halfedge ? m.is_deleted(Halfedge(h.id()))
                                                    : m.is_deleted(Edge(h.id()));
  if (deleted) throw InvalidArgument(handle_text(h, k) + " is deleted");
  return p;
}

Vertex ChunkedMesh::canonical(Vertex v) const {
  Pin p = pin_element(v, ElementKind::Vertex);
  const int64_t s = p->seams.find_vertex(v.idx());
  if (s < 0) return v;
  const uint32_t owner = p->seams.vertex_owner[s];
  if (owner == v.chunk()) return v;
  const uint64_t g = p->seams.vertex_global[s];
  Pin o = pin(owner);
  std::vector<std::pair<uint64_t, uint32_t>>* sorted;
  {
    std::lock_guard<std::mutex> lock(impl_->index_mutex);
    auto it = impl_->by_global.find(owner);
    if (it == impl_->by_global.end()) {
      std::vector<std::pair<uint64_t, uint32_t>> v2;
      for (size_t i = 0; i < o->seams.n_seam_vertices(); ++i)
        v2.emplace_back(o->seams.vertex_global[i], o->seams.vertex_local[i]);
      std::sort(v2.begin(), v2.end());
      it = impl_->by_global.emplace(owner, std::move(v2)).first;
    }
    sorted = &it->second;
  }
  const uint32_t l = find_copy(*o, *sorted, g);
  if (l == Handle::kInvalidIndex)
    throw CorruptError(impl_->store ? impl_->store->path() : "", owner, "seams",
                       "owner has no copy of global vertex " + std::to_string(g));
  return Vertex(owner, l);
}

uint64_t ChunkedMesh::global_id(Vertex v) const {
  return pin_element(v, ElementKind::Vertex)->global_ids[v.idx()];
}

Vec3 ChunkedMesh::position(Vertex v) const {
  return pin_element(v, ElementKind::Vertex)->mesh.position(v);
}

namespace {
/// Walks a true mesh boundary across chunk seams. `x` is the local next (or prev) of a
/// boundary halfedge; while it is a border halfedge, the walk continues around the shared
/// vertex in the neighbour chunks (rotate(face halfedge) gives the next halfedge around it)
/// until it meets a true boundary halfedge.
template <class Rotate>
Halfedge continue_boundary(const ChunkedMesh& m, Halfedge x, Rotate rotate) {
  for (int guard = 0; guard < (1 << 20); ++guard) {
    auto p = m.pin(x.chunk());
    if (p->mesh.is_boundary(x)) {
      const int64_t b = p->seams.find_border(x.idx());
      if (b < 0) return x;  // a true boundary halfedge
      x = Halfedge(p->seams.twin_chunk[b], p->seams.twin_halfedge[b]);
    }
    auto q = m.pin(x.chunk());
    x = rotate(q->mesh, x);
  }
  throw CorruptError("", x.chunk(), "seams", "boundary walk around a seam vertex does not end");
}
}  // namespace

Halfedge ChunkedMesh::next_halfedge(Halfedge h) const {
  Pin p = pin_element(h, ElementKind::Halfedge);
  const Halfedge x = p->mesh.next_halfedge(h);
  if (!p->mesh.is_boundary(h)) return x;  // face loops stay in their chunk
  return continue_boundary(*this, x, [](const HalfedgeMesh& m, Halfedge y) {
    return m.opposite_halfedge(m.prev_halfedge(y));
  });
}

Halfedge ChunkedMesh::prev_halfedge(Halfedge h) const {
  Pin p = pin_element(h, ElementKind::Halfedge);
  const Halfedge x = p->mesh.prev_halfedge(h);
  if (!p->mesh.is_boundary(h)) return x;
  return continue_boundary(*this, x, [](const HalfedgeMesh& m, Halfedge y) {
    return m.opposite_halfedge(m.next_halfedge(y));
  });
}

Halfedge ChunkedMesh::opposite_halfedge(Halfedge h) const {
  Pin p = pin_element(h, ElementKind::Halfedge);
  const Halfedge o = p->mesh.opposite_halfedge(h);
  if (!p->mesh.is_boundary(o)) return o;
  const int64_t b = p->seams.find_border(o.idx());
  if (b < 0) return o;
  return Halfedge(p->seams.twin_chunk[b], p->seams.twin_halfedge[b]);
}

Vertex ChunkedMesh::to_vertex(Halfedge h) const {
  return canonical(pin_element(h, ElementKind::Halfedge)->mesh.to_vertex(h));
}
Vertex ChunkedMesh::from_vertex(Halfedge h) const {
  return canonical(pin_element(h, ElementKind::Halfedge)->mesh.from_vertex(h));
}
Face ChunkedMesh::face(Halfedge h) const {
  return pin_element(h, ElementKind::Halfedge)->mesh.face(h);
}
Halfedge ChunkedMesh::halfedge(Face f) const {
  return pin_element(f, ElementKind::Face)->mesh.halfedge(f);
}

Halfedge ChunkedMesh::halfedge(Vertex v) const {
  v = canonical(v);
  Pin p = pin(v.chunk());
  const HalfedgeMesh& m = p->mesh;
  Halfedge any;
  for (Halfedge h : m.halfedges(v)) {
    if (m.is_boundary(h)) {
      if (p->seams.find_border(h.idx()) < 0) return h;  // true boundary
    } else if (!any.is_valid()) {
      any = h;
    }
  }
  return any;
}

std::vector<Vertex> ChunkedMesh::vertices(Face f) const {
  std::vector<Vertex> out;
  Pin p = pin_element(f, ElementKind::Face);
  for (Vertex v : p->mesh.vertices(f)) out.push_back(canonical(v));
  return out;
}

namespace {
/// Calls fn(chunk, local vertex) for every copy of canonical vertex `v`.
template <class Fn>
void for_each_copy(const ChunkedMesh& m, Vertex v, Fn&& fn) {
  auto p = m.pin(v.chunk());
  fn(*p, v);
  const int64_t s = p->seams.find_vertex(v.idx());
  if (s < 0) return;
  const uint64_t g = p->seams.vertex_global[s];
  for (uint32_t k = p->seams.copy_offsets[s]; k < p->seams.copy_offsets[s + 1]; ++k) {
    const uint32_t c = p->seams.copy_chunks[k];
    auto q = m.pin(c);
    for (size_t i = 0; i < q->seams.n_seam_vertices(); ++i)
      if (q->seams.vertex_global[i] == g) {
        fn(*q, Vertex(c, q->seams.vertex_local[i]));
        break;
      }
  }
}
}  // namespace

std::vector<Vertex> ChunkedMesh::vertices(Vertex v) const {
  v = canonical(v);
  std::vector<Vertex> out;
  for_each_copy(*this, v, [&](const Chunk& c, Vertex local) {
    for (Vertex w : c.mesh.vertices(local)) out.push_back(canonical(w));
  });
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::vector<Face> ChunkedMesh::faces(Vertex v) const {
  v = canonical(v);
  std::vector<Face> out;
  for_each_copy(*this, v, [&](const Chunk& c, Vertex local) {
    for (Face f : c.mesh.faces(local)) out.push_back(f);
  });
  return out;
}

bool ChunkedMesh::is_boundary(Vertex v) const {
  v = canonical(v);
  bool boundary = false;
  for_each_copy(*this, v, [&](const Chunk& c, Vertex local) {
    if (c.mesh.is_isolated(local)) boundary = true;
    for (Halfedge h : c.mesh.halfedges(local))
      if (c.mesh.is_boundary(h) && c.seams.find_border(h.idx()) < 0) boundary = true;
  });
  return boundary;
}

bool ChunkedMesh::is_boundary(Halfedge h) const {
  Pin p = pin_element(h, ElementKind::Halfedge);
  return p->mesh.is_boundary(h) && p->seams.find_border(h.idx()) < 0;
}

bool ChunkedMesh::is_boundary(Face f) const {
  Pin p = pin_element(f, ElementKind::Face);
  for (Halfedge h : p->mesh.halfedges(f))
    if (is_boundary(opposite_halfedge(h))) return true;
  return false;
}

void ChunkedMesh::for_each_vertex(const std::function<void(Vertex)>& fn) const {
  for (uint32_t c = 0; c < n_chunks(); ++c) {
    Pin p = pin(c);
    for (Vertex v : p->mesh.vertices())
      if (p->owns(v)) fn(v);
  }
}

void ChunkedMesh::for_each_face(const std::function<void(Face)>& fn) const {
  for (uint32_t c = 0; c < n_chunks(); ++c) {
    Pin p = pin(c);
    for (Face f : p->mesh.faces()) fn(f);
  }
}

}  // namespace meshpipe
