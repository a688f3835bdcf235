// MemoryBudget: the memory one operation (or one open store and what runs on it) may use,
// shared by named leases. The total is a bound on the peak resident memory the work adds to the
// process (beyond what the process held before it began): `--memory`, MESHPIPE_MEMORY_BUDGET
// and Python's `memory=` all set such a total.
//
// Shares: the work leases (per-thread working sets, query structures, buffers) take at most
// kWorkShare of the total together; one elastic lease, the chunk cache, takes what they leave,
// between kCacheFloor and kCacheCeiling of the total, and is told whenever its share changes;
// what remains is kept for the memory no lease counts (allocator slack, seam tables,
// selections, the caller's objects such as Python's arrays).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace meshpipe {

/// Parse a size such as "1G", "512M", "1.5 GiB", "4096" (bytes; units k/m/g/t/p in powers of
/// 1024, optionally followed by "b" or "ib", case-insensitive). Throws InvalidArgument naming the
/// text on anything else.
uint64_t parse_memory_size(const std::string& text);

/// The default total: MESHPIPE_MEMORY_BUDGET if set (parse_memory_size; InvalidArgument naming
/// the variable if it does not parse or is 0), else half of the available RAM (MemAvailable),
/// at least 64 MiB.
uint64_t default_memory_budget();

class MemoryBudget {
 public:
  /// Work leases together: at most this share of the total.
  static constexpr double kWorkShare = 0.5;
  /// The elastic lease (the cache): at least this share of the total, whatever is leased.
  static constexpr double kCacheFloor = 0.25;
  /// The elastic lease: at most this share (the rest is for what no lease counts).
  static constexpr double kCacheCeiling = 0.6;

  /// @param total  bytes; 0 = default_memory_budget()
  explicit MemoryBudget(uint64_t total = 0);
  ~MemoryBudget();
  MemoryBudget(const MemoryBudget&) = delete;
  MemoryBudget& operator=(const MemoryBudget&) = delete;

  /// A share of the budget held until destroyed or released; movable.
  class Lease {
   public:
    Lease() = default;
    Lease(Lease&& o) noexcept;
    Lease& operator=(Lease&& o) noexcept;
    ~Lease();
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    uint64_t bytes() const { return bytes_; }
    const std::string& name() const { return name_; }
    /// Give the bytes back (the cache gets them again). Idempotent.
    void release();

   private:
    friend class MemoryBudget;
    MemoryBudget* budget_ = nullptr;
    std::string name_;
    uint64_t bytes_ = 0;
  };

  /// The total (a cap lowers it while it lasts).
  uint64_t total() const;
  /// Bytes the work leases may still take: kWorkShare of the total minus the work leased.
  uint64_t work_available() const;
  /// A work lease of exactly `bytes`. Throws BudgetError naming `name`, the bytes and the
  /// budget when work_available() is smaller.
  Lease lease(const std::string& name, uint64_t bytes);
  /// A work lease of what is available up to `want`, at least `at_least` (which is granted
  /// even beyond the work share: the smallest working set an operation can run with; the cache
  /// shrinks to its floor to make room).
  Lease lease_up_to(const std::string& name, uint64_t want, uint64_t at_least = 0);

  /// Register the elastic lease: `on_share(bytes)` is called (under no lock of the budget's,
  /// from the thread that changed the leases) with its share now and whenever it changes.
  /// One at a time; clear_elastic() before the callee goes away.
  void set_elastic(std::function<void(uint64_t)> on_share);
  void clear_elastic();
  /// The elastic lease's share now: the total minus the work leased, within the floor and
  /// ceiling shares.
  uint64_t elastic_share() const;

  /// Lower the total to `bytes` while the returned object lives (an operation on several
  /// meshes gives each a part of its own budget); caps nest, the lowest wins. 0 = no cap.
  class Cap {
   public:
    Cap() = default;
    Cap(Cap&& o) noexcept;
    Cap& operator=(Cap&& o) noexcept;
    ~Cap();
    Cap(const Cap&) = delete;
    Cap& operator=(const Cap&) = delete;

   private:
    friend class MemoryBudget;
    MemoryBudget* budget_ = nullptr;
    uint64_t id_ = 0;
  };
  Cap cap(uint64_t bytes);

  /// The leases held now, by name (for reports and tests).
  std::vector<std::pair<std::string, uint64_t>> leases() const;
  /// The largest sum of work leases held at once so far.
  uint64_t peak_work() const;

 private:
  Lease grant(const std::string& name, uint64_t want, uint64_t at_least, bool exact);
  void give_back(const std::string& name, uint64_t bytes) noexcept;
  void drop_cap(uint64_t id) noexcept;
  /// Calls the elastic callback if its share changed; `lk` is released first.
  void notify(std::unique_lock<std::mutex>& lk);
  uint64_t total_locked() const;
  uint64_t share_locked() const;

  mutable std::mutex mutex_;
  uint64_t total_;
  std::vector<std::pair<uint64_t, uint64_t>> caps_;  // (id, bytes)
  uint64_t next_cap_ = 1;
  std::vector<std::pair<std::string, uint64_t>> leases_;
  uint64_t work_ = 0, peak_work_ = 0;
  std::function<void(uint64_t)> on_share_;
  uint64_t told_share_ = 0;
  std::mutex notify_mutex_;  // one elastic callback at a time, in order
};

}  // namespace meshpipe
