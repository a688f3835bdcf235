#include "ooc/exec.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>

#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "core/error.h"

namespace meshpipe {

int max_threads() {
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const size_t limit =
      tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism);
  return std::max(1, static_cast<int>(std::min<size_t>(size_t(hw), limit)));
}

int threads_for(const MemoryBudget& budget, uint64_t task_bytes, uint64_t n_tasks) {
  uint64_t t = uint64_t(max_threads());
  if (task_bytes > 0) t = std::min(t, budget.work_available() / task_bytes);
  if (n_tasks > 0) t = std::min(t, n_tasks);
  return static_cast<int>(std::max<uint64_t>(t, 1));
}

void run_parallel(MemoryBudget* budget, const std::string& name, uint32_t n,
                  const std::function<void(uint32_t)>& body, const ParallelOptions& o) {
  if (n == 0) return;
  int threads = budget ? threads_for(*budget, o.task_bytes, n) : std::min<int>(max_threads(), n);
  MemoryBudget::Lease lease;
  if (budget && o.task_bytes > 0)
    lease = budget->lease_up_to(name, uint64_t(threads) * o.task_bytes, o.task_bytes);
  if (o.thread_cap) {
    const int cap = o.thread_cap();
    if (cap > 0) threads = std::min(threads, cap);
  }
  std::atomic<uint32_t> done{0};
  std::atomic<bool> stop{false};
  bool cancelled = false;
  std::exception_ptr error;
  std::mutex mu;
  auto task = [&](uint32_t i) {
    if (stop) return;
    try {
      body(i);
    } catch (...) {
      std::lock_guard<std::mutex> l(mu);
      if (!error) error = std::current_exception();
      stop = true;
      return;
    }
    const uint32_t d = ++done;
    if (o.progress) {
      std::lock_guard<std::mutex> l(mu);
      if (!stop && !o.progress(double(d) / n)) {
        cancelled = true;
        stop = true;
      }
    }
  };
  // (an arena of that many threads: the bodies' own parallel loops stay within it too)
  tbb::task_arena arena(threads);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<uint32_t>(0, n, 1), [&](const auto& r) {
      for (uint32_t i = r.begin(); i < r.end(); ++i) task(i);
    });
  });
  if (error) std::rethrow_exception(error);
  if (cancelled) throw Cancelled();
}

struct ThreadLimit::Impl {
  tbb::global_control control;
  explicit Impl(int t) : control(tbb::global_control::max_allowed_parallelism, size_t(t)) {}
};

ThreadLimit::ThreadLimit(int threads) {
  if (threads > 0) impl_ = std::make_unique<Impl>(threads);
}

ThreadLimit::~ThreadLimit() = default;

}  // namespace meshpipe
