// ChunkCache: decoded chunks of a Store held in memory up to a byte budget, LRU, with RAII pins
// and write-back of dirty chunks before eviction. The budget is a promise: resident decoded
// chunks never exceed it (a single chunk larger than the budget is the one exception, and is
// reported in the statistics).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <thread>

#include "ooc/chunk.h"
#include "ooc/store.h"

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

/// Parse a memory size: "1G", "512M", "64k", "1.5G", "1000000" (bytes). Case-insensitive,
/// optional "B"/"iB" suffix; powers of 1024.
/// @throws InvalidArgument naming the text if it is not a size
uint64_t parse_memory_size(const std::string& text);

/// The default budget: MESHPIPE_MEMORY_BUDGET if set (parse_memory_size), else half of the
/// available memory (MemAvailable in /proc/meminfo), at least 64 MiB.
uint64_t default_memory_budget();

class ChunkCache {
 public:
  /// @param store   the store to page from (must outlive the cache)
  /// @param budget  bytes of decoded chunks held at most; 0 = default_memory_budget()
  ChunkCache(Store& store, uint64_t budget = 0);
  /// Writes back dirty chunks (errors are swallowed here; call flush() to see them).
  ~ChunkCache();
  ChunkCache(const ChunkCache&) = delete;
  ChunkCache& operator=(const ChunkCache&) = delete;

  class Pin;
  /// Pin chunk `id`: loads it if needed (evicting unpinned chunks, least recently used first,
  /// writing dirty ones back first). Blocks while the budget is full of chunks pinned by other
  /// threads. Thread-safe; two threads pinning the same chunk share one copy.
  /// @throws InvalidArgument for an unknown id, CorruptError for a bad chunk file,
  ///         BudgetError if this thread alone pins more than the budget allows
  Pin pin(uint32_t id);
  /// Write every dirty chunk back to the store (new files for the staged generation).
  void flush();
  /// Drop every unpinned chunk (after flushing dirty ones).
  void clear();

  uint64_t budget() const;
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
    /// Call update_size() after growing it a lot so the budget accounting follows.
    Chunk& mutable_chunk();
    /// Recompute the chunk's memory size for the budget.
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
