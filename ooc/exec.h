// The executor: every parallel run over chunks (or other tasks that each hold a working set)
// goes through run_parallel, which picks the thread count from the memory budget and the
// tasks' working-set estimate and leases that memory for the run (the chunk cache gives it
// up meanwhile), so that the run's peak stays within the budget. ThreadLimit is the process's
// only cap on TBB's threads.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "core/memory_budget.h"
#include "core/mesh_stream.h"

namespace meshpipe {

/// Threads the process may run: the hardware threads, within any ThreadLimit; at least 1.
int max_threads();

/// Threads for `n_tasks` tasks needing `task_bytes` of working memory each from `budget`:
/// as many as its work share holds (budget.work_available() / task_bytes), at most
/// max_threads() and n_tasks, at least 1 (one task at a time is the least any run needs).
/// task_bytes 0 = no working set (max_threads()).
int threads_for(const MemoryBudget& budget, uint64_t task_bytes, uint64_t n_tasks);

struct ParallelOptions {
  /// Working memory one task holds while it runs, besides what others count (the chunk it
  /// pins is the cache's); 0 = none.
  uint64_t task_bytes = 0;
  /// Called once the run's lease is taken (the cache has shrunk for it): at most this many
  /// threads, e.g. what the cache's pins allow now; 0 or unset = no further limit.
  std::function<int()> thread_cap;
  /// Called after each task with the fraction done; returning false cancels the run.
  ProgressFn progress;
};

/// Runs `body(i)` for every i in [0, n) in parallel, on threads_for(budget, task_bytes, n)
/// threads (within options.thread_cap), holding a lease named `name` of threads × task_bytes
/// of `budget` for the run.
/// @param budget  the budget the run's working sets come from; nullptr = no accounting
///                (threads: max_threads())
/// @throws Cancelled when the progress callback returned false (after the running tasks end:
///         tasks not started are skipped); the first exception of a body, after the running
///         tasks end; BudgetError never (a run gets one thread's share at least)
void run_parallel(MemoryBudget* budget, const std::string& name, uint32_t n,
                  const std::function<void(uint32_t)>& body, const ParallelOptions& options = {});

/// While it lives, every parallel loop of the process runs on at most `threads` threads
/// (TBB's global_control). 0 = no limit. Nested limits: the lowest wins.
class ThreadLimit {
 public:
  explicit ThreadLimit(int threads);
  ~ThreadLimit();
  ThreadLimit(const ThreadLimit&) = delete;
  ThreadLimit& operator=(const ThreadLimit&) = delete;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace meshpipe
