// An allocator for large arrays (the engines' working arrays and every mesh property): blocks
// of 1 MiB and more are mapped directly (mmap, 2 MiB aligned) and advised as transparent huge
// pages (MADV_HUGEPAGE), which cuts the page-fault cost of touching fresh memory (the dominant
// cost of building big arrays on virtual machines), and unmapped when freed, so that they never
// linger in malloc's arenas (glibc serves blocks of up to 32 MiB from its arenas once one such
// block was freed, and arrays of changing sizes allocated and freed one after another leave
// those arenas full of holes the process keeps: its RSS then goes over the memory in use).
// Smaller blocks come from malloc as usual. Elements are default-initialized: `resize(n)` or
// `HugeVector<T>(n)` of plain numbers leaves them unwritten (and fresh pages untouched, for the
// caller's parallel loop to write first: the first writes of fresh memory are most of the cost
// of a big array on a virtual machine). Write what you read; pass a value to have one.
#pragma once

#include <sys/mman.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <iterator>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace meshpipe {

template <class T>
struct HugeAllocator {
  using value_type = T;
  static constexpr size_t kHuge = size_t(2) << 20;
  /// Blocks from this size on are mapped (a huge page for a block of half one: the faults of
  /// 256 small pages cost more than the 1 MiB or less left unused).
  static constexpr size_t kMapFrom = size_t(1) << 20;
  HugeAllocator() = default;
  template <class U>
  HugeAllocator(const HugeAllocator<U>&) {}
  static size_t mapped_size(size_t bytes) { return (bytes + 2 * kHuge - 1) / kHuge * kHuge; }
  /// The memory a block of `bytes` takes once written: whole huge pages if it is mapped.
  static size_t footprint(size_t bytes) { return bytes >= kMapFrom ? body_size(bytes) : bytes; }
  /// What a mapped block of `bytes` takes: whole huge pages (rounding to small pages at the
  /// tail saved 1-5% of the peak, and its faults cost 8-15% more time).
  static size_t body_size(size_t bytes) { return (bytes + kHuge - 1) / kHuge * kHuge; }
  T* allocate(size_t n) {
    const size_t bytes = n * sizeof(T);
    if (bytes >= kMapFrom) {
      // over-map by one huge page and align inside; the head and tail are unmapped at once
      const size_t len = mapped_size(bytes);
      void* m = ::mmap(nullptr, len, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
      if (m == MAP_FAILED) throw std::bad_alloc();
      const uintptr_t a = (reinterpret_cast<uintptr_t>(m) + kHuge - 1) & ~(uintptr_t(kHuge) - 1);
      const size_t head = a - reinterpret_cast<uintptr_t>(m);
      const size_t body = body_size(bytes);
      if (head) ::munmap(m, head);
      if (len - head - body) ::munmap(reinterpret_cast<void*>(a + body), len - head - body);
      ::madvise(reinterpret_cast<void*>(a), body, MADV_HUGEPAGE);
      return reinterpret_cast<T*>(a);
    }
    void* p = std::malloc(bytes ? bytes : 1);
    if (!p) throw std::bad_alloc();
    return static_cast<T*>(p);
  }
  void deallocate(T* p, size_t n) {
    const size_t bytes = n * sizeof(T);
    if (bytes >= kMapFrom)
      ::munmap(p, body_size(bytes));
    else
      std::free(p);
  }
  /// Default-initialization (nothing written for plain numbers); other constructions as usual.
  template <class U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible<U>::value) {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
  template <class U>
  bool operator==(const HugeAllocator<U>&) const {
    return true;
  }
  template <class U>
  bool operator!=(const HugeAllocator<U>&) const {
    return false;
  }
};

/// A std::vector whose large buffers use huge pages.
template <class T>
using HugeVector = std::vector<T, HugeAllocator<T>>;

/// Ask for transparent huge pages under the whole 2 MiB pages of [p, p + bytes), before they
/// are first written (the first writes then fault once per 2 MiB instead of once per 4 KiB:
/// on a virtual machine a fault costs microseconds). Below 4 MiB nothing is done. Memory
/// that was written already keeps its pages; nothing breaks if the kernel says no.
inline void advise_huge(const void* p, size_t bytes) {
  constexpr uintptr_t kPage = uintptr_t(2) << 20;
  if (bytes < 2 * kPage) return;
  const uintptr_t a = (reinterpret_cast<uintptr_t>(p) + kPage - 1) & ~(kPage - 1);
  const uintptr_t e = (reinterpret_cast<uintptr_t>(p) + bytes) & ~(kPage - 1);
  if (e > a) ::madvise(reinterpret_cast<void*>(a), e - a, MADV_HUGEPAGE);
}

/// v.reserve(n) for any std::vector, the new buffer advised as huge pages before the elements
/// are moved into it (so only when the capacity grows).
template <class V>
void reserve_huge(V& v, size_t n) {
  if (n <= v.capacity()) return;
  using T = typename V::value_type;
  if (v.empty()) {
    v.reserve(n);
    advise_huge(v.data(), n * sizeof(T));
    return;
  }
  V w(v.get_allocator());
  w.reserve(n);
  advise_huge(w.data(), n * sizeof(T));
  w.insert(w.end(), std::make_move_iterator(v.begin()), std::make_move_iterator(v.end()));
  v.swap(w);
}

}  // namespace meshpipe
