// ChunkCache: decoded chunks of a Store held in memory up to a byte budget, LRU, with RAII pins
// and write-back of dirty chunks before eviction. The budget is a promise: resident decoded
// chunks never exceed it. The exceptions, all visible in the statistics: a single chunk larger
// than the budget (over_budget_pins); chunks grown by their pin holders beyond what eviction
// of unpinned chunks can absorb; a first load whose decoded size exceeds the estimate made
// from the manifest while the rest of the budget is pinned (the estimate follows the sizes
// measured so far, so this is rare and small).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <thread>

#include "core/memory_budget.h"
#include "ooc/store/chunk.h"
#include "ooc/store/store.h"

namespace meshpipe {

/// Cache statistics (printed by `--stats`).
struct CacheStats {
  uint64_t hits = 0;            ///< pins served from memory
  uint64_t misses = 0;          ///< pins that had to read the chunk
  uint64_t evictions = 0;       ///< chunks dropped to stay within the budget
  uint64_t writebacks = 0;      ///< dirty chunks written to the store
  uint64_t bytes_read = 0;      ///< chunk file bytes read
  uint64_t bytes_written = 0;   ///< chunk file bytes written
  uint64_t resident_bytes = 0;  ///< decoded bytes held now
  uint64_t peak_resident_bytes = 0;
  uint64_t over_budget_pins = 0;  ///< pins of a chunk larger than the whole budget
  uint64_t budget_bytes = 0;
};

class ChunkCache {
 public:
  /// @param store   the store to page from (must outlive the cache)
  /// @param budget  bytes of decoded chunks held at most; 0 = default_memory_budget()
  ChunkCache(Store& store, uint64_t budget = 0);
  /// Writes back dirty chunks (errors are swallowed here; call flush() to see them).
  /// Every Pin of the cache must be gone by then.
  ~ChunkCache();
  ChunkCache(const ChunkCache&) = delete;
  ChunkCache& operator=(const ChunkCache&) = delete;

  class Pin;
  /// Pin chunk `id`: loads it if needed (evicting unpinned chunks, least recently used first,
  /// writing dirty ones back first). Blocks while the budget is full of chunks pinned by other
  /// threads. Thread-safe; two threads pinning the same chunk share one copy (a thread that
  /// pins a chunk another thread is loading waits for that load). The store is read with the
  /// cache unlocked, so threads load different chunks in parallel. Before the first load of a
  /// chunk its size is estimated from the manifest; if the decoded chunk is larger and the
  /// rest of the budget is pinned, the cache is over budget until pins are released.
  /// A chunk larger than the whole budget is loaded once nothing else is resident.
  /// @param id  a chunk of the store's staged manifest
  /// @throws InvalidArgument for an unknown id, CorruptError for a bad chunk file (or another
  ///         error of Store::read_chunk / write_chunk, the cache staying consistent),
  ///         BudgetError if this thread's own pins leave no room for the chunk (the message
  ///         gives the budget and the chunk size), or if every thread holding pins waits for
  ///         room, so that none could ever unpin (one of them throws instead of all hanging).
  ///         A pin counts for the thread that made it, even when moved to another thread.
  Pin pin(uint32_t id);
  /// Write every dirty chunk back to the store (new files for the staged generation), pinned
  /// or not, and mark it clean; Store::commit() publishes them. Pinned chunks must not be
  /// modified while flush() runs.
  /// @throws what Store::write_chunk throws (after trying every chunk; the failed ones stay
  ///         dirty)
  void flush();
  /// Drop every unpinned chunk (after flushing dirty ones).
  void clear();

  uint64_t budget() const;
  /// Change the budget (0 = default_memory_budget()): a lower one evicts unpinned chunks
  /// (writing dirty ones back) until the resident chunks fit it or only pinned ones are left;
  /// pins made after it are held to it.
  void set_budget(uint64_t budget);
  CacheStats stats() const;
  Store& store();

  /// An RAII pin: the chunk stays in memory while the pin lives.
  class Pin {
   public:
    Pin() = default;
    Pin(Pin&&) noexcept;
    Pin& operator=(Pin&&) noexcept;
    ~Pin();
    const Chunk& operator*() const { return *chunk_; }
    const Chunk* operator->() const { return chunk_; }
    const Chunk& chunk() const { return *chunk_; }
    /// Mutable access; marks the chunk dirty (written back before eviction or on flush()).
    /// Call update_size() after growing it a lot so the budget accounting follows. Threads
    /// sharing a chunk must synchronize their modifications themselves.
    /// @throws InvalidArgument on an empty pin
    Chunk& mutable_chunk();
    /// Recompute the chunk's memory size for the budget, evicting unpinned chunks (writing
    /// dirty ones back) if it is over budget now. Never waits: growth of pinned chunks can
    /// leave the cache over budget (shown in resident_bytes / peak_resident_bytes). No-op on
    /// an empty pin.
    void update_size();
    explicit operator bool() const { return chunk_ != nullptr; }

   private:
    friend class ChunkCache;
    struct Entry;
    Pin(ChunkCache* cache, Entry* entry, Chunk* chunk, std::thread::id owner)
        : cache_(cache), entry_(entry), chunk_(chunk), owner_(owner) {}
    void release() noexcept;
    ChunkCache* cache_ = nullptr;
    Entry* entry_ = nullptr;
    Chunk* chunk_ = nullptr;
    /// The thread that made the pin: the budget check charges the pin to it, even if the
    /// handle is moved to another thread.
    std::thread::id owner_;
  };

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace meshpipe
