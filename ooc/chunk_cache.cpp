// ChunkCache: LRU of decoded chunks under a byte budget.
//
// Locking: one mutex guards every entry, the LRU list and the statistics; store reads and
// writes run with the mutex released, so threads load (and write back) different chunks in
// parallel. An entry being loaded or written back is in a transient state (Loading, Writing):
// a thread that wants it waits on the condition variable instead of touching it.
//
// Accounting: an entry's `size` is what it counts against the budget. Before a load the
// loader reserves an estimate (the size measured the last time the chunk was resident, else
// one computed from the manifest counts); after the load the reservation is corrected to
// Chunk::memory_bytes(), evicting more if the estimate was low.
//
// Waiting and deadlock: a pin that finds the budget full of pinned chunks waits for an unpin.
// If the calling thread's own pins alone leave no room, it throws BudgetError at once. If all
// threads that hold pins wait inside the cache (and no store I/O is running), nobody can ever
// unpin: one of the waiting pin holders is chosen and throws BudgetError instead of hanging.
#include "ooc/chunk_cache.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <list>
#include <mutex>
#include <sstream>
#include <unordered_map>
#include <utility>
#include <vector>

#include <unistd.h>

#include "core/error.h"

namespace meshpipe {

// ------------------------------------------------------------------------------ entries

/// One cached chunk. Every field is guarded by Impl::mutex, except `chunk`'s contents, which
/// belong to the pin holders while Ready and to the loader / writer while Loading / Writing.
struct ChunkCache::Pin::Entry {
  enum class State { Loading, Ready, Writing };

  explicit Entry(uint32_t chunk_id) : id(chunk_id) {}

  uint32_t id;
  State state = State::Loading;
  std::unique_ptr<Chunk> chunk;  ///< set once Ready
  uint64_t size = 0;             ///< bytes counted against the budget
  uint32_t pins = 0;
  bool dirty = false;
  uint64_t version = 0;  ///< bumped by mutable_chunk(); a write-back cleans only its version
  bool in_lru = false;   ///< unpinned and resident: a candidate for eviction
  std::list<Entry*>::iterator lru_pos;
  /// Threads holding pins on this entry and how many each.
  std::vector<std::pair<std::thread::id, uint32_t>> holders;
};

namespace {

/// Per thread that holds pins or waits in the cache.
struct ThreadState {
  uint32_t pins = 0;        ///< live pins made by the thread
  uint64_t bytes = 0;       ///< sizes of the distinct entries it pins
  bool waiting = false;     ///< blocked on the condition variable
  uint64_t seen_epoch = 0;  ///< the state it found no progress in before waiting
};

std::string mib(uint64_t bytes) {
  std::ostringstream s;
  s.precision(3);
  s << bytes << " bytes (" << double(bytes) / double(uint64_t(1) << 20) << " MiB)";
  return s.str();
}

/// Bytes of one value of a property type once decoded.
uint64_t property_value_bytes(PropertyType t) {
  uint64_t bytes = 8;  // (a type of its own: about a pointer's)
  visit_property_type(t, [&](auto v) { bytes = sizeof(v); });
  return bytes;
}

}  // namespace

struct ChunkCache::Impl {
  using Entry = Pin::Entry;
  using State = Entry::State;

  Impl(Store& s, uint64_t b) : store(s), budget(b) {
    infos = store.staged().chunks;
    schemas = store.staged().properties;
    stats.budget_bytes = budget;
  }

  Store& store;
  std::atomic<uint64_t> budget;  ///< (changed under the mutex; read anywhere)

  mutable std::mutex mutex;
  std::condition_variable cv;
  std::unordered_map<uint32_t, std::unique_ptr<Entry>> entries;
  std::list<Entry*> lru;  ///< unpinned resident entries, most recently used first
  std::unordered_map<std::thread::id, ThreadState> threads;
  /// Bumped whenever something changes that could let a waiting thread proceed.
  uint64_t epoch = 0;
  /// A thread chosen to throw BudgetError to break a deadlock (valid if has_victim).
  std::thread::id victim;
  bool has_victim = false;
  int io_in_flight = 0;      ///< store reads and writes running with the mutex released
  int active = 0;            ///< threads inside pin() and not waiting
  int writes_in_flight = 0;  ///< of which writes

  // Snapshot of the staged manifest's chunk entries (Store::staged() is not safe to read
  // while our own write-backs update it; write-backs update the snapshot instead).
  std::vector<ChunkInfo> infos;
  std::vector<PropertySchema> schemas;
  std::unordered_map<uint32_t, uint64_t> known_size;  ///< last measured size per chunk
  double estimate_ratio = 1.0;  ///< max seen of measured size / formula estimate

  CacheStats stats;

  void changed() {
    ++epoch;
    cv.notify_all();
  }

  // ---------------------------------------------------------------- ids and sizes

  bool known(uint32_t id) const { return id < infos.size() && !infos[id].file.empty(); }

  void check_id(std::unique_lock<std::mutex>& lk, uint32_t id) {
    if (known(id)) return;
    // The store may have gained chunks since the cache was made: re-read the manifest once
    // no write-back of ours is updating it.
    cv.wait(lk, [&] { return writes_in_flight == 0; });
    infos = store.staged().chunks;
    if (!known(id)) {
      throw InvalidArgument("chunk " + std::to_string(id) + " is not in store '" + store.path() +
                            "' (" + std::to_string(infos.size()) + " chunks)");
    }
  }

  /// Decoded size computed from the manifest counts (connectivity, positions, global ids,
  /// seam table, user properties), without allocation slack.
  uint64_t formula_size(uint32_t id) const {
    const ChunkInfo& c = infos[id];
    const uint64_t halfedges = 2 * c.edges;
    uint64_t b = sizeof(Chunk);
    b += c.vertices * (sizeof(Vec3) + 4 + 1 + 8);  // position, halfedge, deleted, global id
    b += halfedges * 16 + c.edges * 1;             // next/prev/vertex/face, deleted
    b += c.faces * (4 + 1);                        // halfedge, deleted
    b += c.seam_vertices * (4 + 8 + 4 + 4 + 4) + c.border_halfedges * 12;
    for (const PropertySchema& p : schemas) {
      const uint64_t n = p.kind == ElementKind::Vertex     ? c.vertices
                         : p.kind == ElementKind::Halfedge ? halfedges
                         : p.kind == ElementKind::Edge     ? c.edges
                                                           : c.faces;
      b += n * property_value_bytes(p.type);
    }
    return b;
  }

  uint64_t estimate(uint32_t id) const {
    if (auto it = known_size.find(id); it != known_size.end()) return it->second;
    return static_cast<uint64_t>(double(formula_size(id)) * estimate_ratio);
  }

  void learn(uint32_t id, uint64_t measured) {
    known_size[id] = measured;
    const uint64_t f = formula_size(id);
    if (f > 0) estimate_ratio = std::max(estimate_ratio, double(measured) / double(f));
  }

  /// Change what `e` counts against the budget (and against the threads pinning it).
  void set_size(Entry* e, uint64_t size) {
    stats.resident_bytes = stats.resident_bytes - e->size + size;
    for (auto& h : e->holders) {
      ThreadState& t = threads[h.first];
      t.bytes = t.bytes - e->size + size;
    }
    e->size = size;
    stats.peak_resident_bytes = std::max(stats.peak_resident_bytes, stats.resident_bytes);
  }

  uint64_t own_bytes(std::thread::id me) const {
    auto it = threads.find(me);
    return it == threads.end() ? 0 : it->second.bytes;
  }

  // ---------------------------------------------------------------- pins

  void add_pin(Entry* e, std::thread::id me) {
    if (e->in_lru) {
      lru.erase(e->lru_pos);
      e->in_lru = false;
    }
    ++e->pins;
    ThreadState& t = threads[me];
    ++t.pins;
    auto h = std::find_if(e->holders.begin(), e->holders.end(),
                          [&](const auto& x) { return x.first == me; });
    if (h == e->holders.end()) {
      e->holders.emplace_back(me, 1);
      t.bytes += e->size;
    } else {
      ++h->second;
    }
    if (e->size > budget) ++stats.over_budget_pins;
  }

  void remove_pin(Entry* e, std::thread::id owner) {
    auto h = std::find_if(e->holders.begin(), e->holders.end(),
                          [&](const auto& x) { return x.first == owner; });
    auto t = threads.find(owner);
    if (h != e->holders.end() && --h->second == 0) {
      e->holders.erase(h);
      if (t != threads.end()) t->second.bytes -= e->size;
    }
    if (t != threads.end() && --t->second.pins == 0 && !t->second.waiting) threads.erase(t);
    if (--e->pins == 0) {
      lru.push_front(e);
      e->lru_pos = lru.begin();
      e->in_lru = true;
    }
    changed();
  }

  // ---------------------------------------------------------------- waiting

  /// True if no thread that holds pins can ever release one: every thread inside pin() waits,
  /// each having found nothing to do in the current state (epoch), every thread that holds
  /// pins is among them, and no store I/O is running. A thread outside the cache without pins
  /// cannot free memory, so it cannot end the wait either.
  bool deadlocked() const {
    if (io_in_flight > 0 || active > 0) return false;
    bool any = false;
    for (const auto& [id, t] : threads) {
      if (t.waiting && t.seen_epoch != epoch) return false;  // woken, not yet looked again
      if (t.pins == 0) continue;
      if (!t.waiting) return false;
      any = true;
    }
    return any;
  }

  /// Wait for a change. Throws BudgetError if waiting would never end (see deadlocked()) and
  /// this thread holds pins, or if another thread chose this one to break a deadlock.
  /// @param what  what the thread waits for, for the message
  void wait(std::unique_lock<std::mutex>& lk, std::thread::id me, const std::string& what) {
    ThreadState& t = threads[me];  // node-based map: the reference stays valid
    t.waiting = true;
    t.seen_epoch = epoch;
    --active;
    auto resume = [&] {
      ++active;
      t.waiting = false;
      if (t.pins == 0) threads.erase(me);
    };
    auto fail = [&](const std::string& why) {
      const uint64_t held = t.bytes;
      const uint32_t pins = t.pins;
      resume();
      throw BudgetError("memory budget of " + mib(budget) + " cannot be met: " + what + "; " + why +
                        " (this thread pins " + std::to_string(pins) + " chunks, " + mib(held) +
                        "); pin fewer chunks at once or raise the budget");
    };
    if (!has_victim && deadlocked()) {
      if (t.pins > 0) fail("every thread holding pins is waiting for room");
      for (const auto& [id, other] : threads) {
        if (other.pins > 0) {
          victim = id;
          has_victim = true;
          break;
        }
      }
      cv.notify_all();
    }
    cv.wait(lk);
    if (has_victim && victim == me) {
      has_victim = false;
      fail("every thread holding pins is waiting for room, and this one was chosen to give up");
    }
    resume();
  }

  // ---------------------------------------------------------------- eviction and write-back

  /// Write `e` (Ready and dirty) to the store with the mutex released. The entry stays where
  /// it is (pinned or in the LRU) and is Ready and clean afterwards, unless it was modified
  /// meanwhile. On failure it stays dirty and the error propagates.
  void write_back(std::unique_lock<std::mutex>& lk, Entry* e) {
    e->state = State::Writing;
    const uint64_t version = e->version;
    ++io_in_flight;
    ++writes_in_flight;
    ChunkInfo info;
    std::exception_ptr error;
    lk.unlock();
    try {
      info = store.write_chunk(*e->chunk);
    } catch (...) {
      error = std::current_exception();
    }
    lk.lock();
    --io_in_flight;
    --writes_in_flight;
    e->state = State::Ready;
    changed();
    if (error) std::rethrow_exception(error);
    if (e->version == version) e->dirty = false;
    ++stats.writebacks;
    stats.bytes_written += info.file_bytes;
    if (e->id >= infos.size()) infos.resize(e->id + 1);
    infos[e->id] = info;
  }

  /// Make progress towards freeing memory: drop the least recently used unpinned chunk, or
  /// write it back first if it is dirty (it is dropped on a later call unless pinned again).
  /// @return false if there is no unpinned chunk to evict
  bool evict_one(std::unique_lock<std::mutex>& lk) {
    for (auto it = lru.rbegin(); it != lru.rend(); ++it) {
      Entry* v = *it;
      if (v->state != State::Ready) continue;  // being written back by another thread
      if (v->dirty) {
        write_back(lk, v);
        return true;
      }
      lru.erase(std::next(it).base());
      v->in_lru = false;
      set_size(v, 0);
      ++stats.evictions;
      auto node = entries.find(v->id);
      std::unique_ptr<Entry> dead = std::move(node->second);
      entries.erase(node);
      changed();
      lk.unlock();  // free the chunk's memory outside the lock
      dead.reset();
      lk.lock();
      return true;
    }
    return false;
  }

  /// Make room so that `e` (being loaded by this thread, not pinned) can count `extra` more
  /// bytes: evict, write back, wait for unpins.
  /// @param wait_allowed  false: only evict, then accept going over the budget (after a load
  ///                      whose estimate was low: the chunk is in memory already)
  void make_room(std::unique_lock<std::mutex>& lk, Entry* e, uint64_t extra, std::thread::id me,
                 bool wait_allowed) {
    for (;;) {
      const uint64_t total = e->size + extra;
      const bool fits = total > budget ? stats.resident_bytes == e->size  // alone: allowed
                                       : stats.resident_bytes + extra <= budget;
      if (fits) return;
      const uint64_t own = own_bytes(me);
      if (wait_allowed && own > 0 && own + total > budget) {
        throw BudgetError("memory budget of " + mib(budget) + " cannot be met: chunk " +
                          std::to_string(e->id) + " needs " + mib(total) +
                          " but this thread already pins " + mib(own) +
                          " (its own pins would have to be released first); pin fewer chunks "
                          "at once or raise the budget");
      }
      if (evict_one(lk)) continue;
      if (!wait_allowed) return;
      wait(lk, me, "chunk " + std::to_string(e->id) + " needs " + mib(total));
    }
  }

  /// Remove an entry whose load failed and wake the threads waiting for it.
  void drop_failed(Entry* e) {
    set_size(e, 0);
    entries.erase(e->id);
    changed();
  }
};

// ------------------------------------------------------------------------------ ChunkCache

ChunkCache::ChunkCache(Store& store, uint64_t budget)
    : impl_(std::make_unique<Impl>(store, budget == 0 ? default_memory_budget() : budget)) {}

ChunkCache::~ChunkCache() {
  try {
    flush();
  } catch (...) {
    // Documented: errors are swallowed here; flush() reports them.
  }
}

ChunkCache::Pin ChunkCache::pin(uint32_t id) {
  Impl& c = *impl_;
  const std::thread::id me = std::this_thread::get_id();
  std::unique_lock<std::mutex> lk(c.mutex);
  ++c.active;
  struct Leave {  // runs before `lk` unlocks, on every way out
    int& active;
    ~Leave() { --active; }
  } leave{c.active};
  c.check_id(lk, id);

  for (;;) {
    auto it = c.entries.find(id);
    if (it == c.entries.end()) break;
    Pin::Entry* e = it->second.get();
    if (e->state == Impl::State::Ready) {
      ++c.stats.hits;
      c.add_pin(e, me);
      return Pin(this, e, e->chunk.get(), me);
    }
    // Being loaded or written back by another thread: wait for it, never load it twice.
    c.wait(lk, me, "waiting for chunk " + std::to_string(id) + " to be loaded");
  }

  // A miss: this thread loads the chunk. The Loading entry makes other pins of it wait.
  auto owned = std::make_unique<Pin::Entry>(id);
  Pin::Entry* e = owned.get();
  c.entries.emplace(id, std::move(owned));
  try {
    const uint64_t reserve = c.estimate(id);
    c.make_room(lk, e, reserve, me, true);
    c.set_size(e, reserve);

    ++c.io_in_flight;
    std::unique_ptr<Chunk> chunk;
    std::exception_ptr error;
    lk.unlock();
    try {
      chunk = std::make_unique<Chunk>(c.store.read_chunk(id));
    } catch (...) {
      error = std::current_exception();
    }
    lk.lock();
    --c.io_in_flight;
    if (error) std::rethrow_exception(error);

    const uint64_t measured = chunk->memory_bytes();
    c.learn(id, measured);
    if (measured > e->size) c.make_room(lk, e, measured - e->size, me, false);
    c.set_size(e, measured);
    e->chunk = std::move(chunk);
  } catch (...) {
    c.drop_failed(e);
    throw;
  }
  e->state = Impl::State::Ready;
  ++c.stats.misses;
  c.stats.bytes_read += c.infos[id].file_bytes;
  c.add_pin(e, me);
  c.changed();
  return Pin(this, e, e->chunk.get(), me);
}

void ChunkCache::flush() {
  Impl& c = *impl_;
  std::unique_lock<std::mutex> lk(c.mutex);
  std::vector<uint32_t> dirty;
  for (const auto& [id, e] : c.entries) {
    if (e->dirty) dirty.push_back(id);
  }
  std::sort(dirty.begin(), dirty.end());
  std::exception_ptr first_error;
  for (uint32_t id : dirty) {
    for (;;) {
      auto it = c.entries.find(id);
      if (it == c.entries.end() || !it->second->dirty) break;
      Pin::Entry* e = it->second.get();
      if (e->state == Impl::State::Ready) {
        try {
          c.write_back(lk, e);
        } catch (...) {
          if (!first_error) first_error = std::current_exception();
        }
        break;
      }
      c.cv.wait(lk);  // an eviction is writing it back; that always finishes
    }
  }
  if (first_error) std::rethrow_exception(first_error);
}

void ChunkCache::clear() {
  flush();
  Impl& c = *impl_;
  std::vector<std::unique_ptr<Pin::Entry>> dead;
  {
    std::lock_guard<std::mutex> lk(c.mutex);
    for (auto it = c.lru.begin(); it != c.lru.end();) {
      Pin::Entry* e = *it;
      if (e->state != Impl::State::Ready || e->dirty) {
        ++it;
        continue;
      }
      it = c.lru.erase(it);
      e->in_lru = false;
      c.set_size(e, 0);
      auto node = c.entries.find(e->id);
      dead.push_back(std::move(node->second));
      c.entries.erase(node);
    }
    c.changed();
  }
  // `dead` frees the chunks here, outside the lock.
}

uint64_t ChunkCache::budget() const {
  return impl_->budget;
}

void ChunkCache::set_budget(uint64_t budget) {
  Impl& c = *impl_;
  std::unique_lock<std::mutex> lk(c.mutex);
  c.budget = budget == 0 ? default_memory_budget() : budget;
  c.stats.budget_bytes = c.budget;
  while (c.stats.resident_bytes > c.budget && c.evict_one(lk)) {
  }
  c.changed();
}

CacheStats ChunkCache::stats() const {
  std::lock_guard<std::mutex> lk(impl_->mutex);
  return impl_->stats;
}

Store& ChunkCache::store() {
  return impl_->store;
}

// ------------------------------------------------------------------------------ Pin

ChunkCache::Pin::Pin(Pin&& o) noexcept
    : cache_(o.cache_), entry_(o.entry_), chunk_(o.chunk_), owner_(o.owner_) {
  o.cache_ = nullptr;
  o.entry_ = nullptr;
  o.chunk_ = nullptr;
}

ChunkCache::Pin& ChunkCache::Pin::operator=(Pin&& o) noexcept {
  if (this != &o) {
    release();
    cache_ = o.cache_;
    entry_ = o.entry_;
    chunk_ = o.chunk_;
    owner_ = o.owner_;
    o.cache_ = nullptr;
    o.entry_ = nullptr;
    o.chunk_ = nullptr;
  }
  return *this;
}

ChunkCache::Pin::~Pin() {
  release();
}

void ChunkCache::Pin::release() noexcept {
  if (!cache_) return;
  Impl& c = *cache_->impl_;
  {
    std::lock_guard<std::mutex> lk(c.mutex);
    c.remove_pin(entry_, owner_);
  }
  cache_ = nullptr;
  entry_ = nullptr;
  chunk_ = nullptr;
}

Chunk& ChunkCache::Pin::mutable_chunk() {
  if (!cache_) throw InvalidArgument("mutable_chunk() on an empty ChunkCache::Pin");
  Impl& c = *cache_->impl_;
  std::lock_guard<std::mutex> lk(c.mutex);
  entry_->dirty = true;
  ++entry_->version;
  return *chunk_;
}

void ChunkCache::Pin::update_size() {
  if (!cache_) return;
  const uint64_t size = chunk_->memory_bytes();  // the holder's chunk: no lock needed
  Impl& c = *cache_->impl_;
  std::unique_lock<std::mutex> lk(c.mutex);
  const uint64_t old = entry_->size;
  c.set_size(entry_, size);
  c.known_size[entry_->id] = size;
  if (size < old) c.changed();
  // Evict unpinned chunks to get back under the budget; never wait here (the caller holds
  // this pin, waiting could deadlock), so pinned growth may leave the cache over budget.
  while (c.stats.resident_bytes > c.budget && c.evict_one(lk)) {
  }
}

}  // namespace meshpipe
