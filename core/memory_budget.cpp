#include "core/memory_budget.h"

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include <unistd.h>

#include "core/error.h"

namespace meshpipe {

// ------------------------------------------------------------------------------ memory sizes

namespace {

constexpr uint64_t kMiB = uint64_t(1) << 20;
constexpr uint64_t kMinDefaultBudget = 64 * kMiB;

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

[[noreturn]] void bad_size(const std::string& text, const std::string& why) {
  throw InvalidArgument("invalid memory size '" + text + "': " + why +
                        " (examples: 1G, 512M, 64k, 1.5G, 100MiB, 1000000)");
}

}  // namespace

uint64_t parse_memory_size(const std::string& text) {
  size_t b = 0, e = text.size();
  while (b < e && std::isspace(static_cast<unsigned char>(text[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(text[e - 1]))) --e;
  if (b == e) bad_size(text, "empty");

  // Number: digits, optionally '.' and more digits.
  size_t i = b;
  unsigned __int128 whole = 0;
  size_t n_whole = 0;
  for (; i < e && std::isdigit(static_cast<unsigned char>(text[i])); ++i, ++n_whole) {
    whole = whole * 10 + unsigned(text[i] - '0');
    if (whole > UINT64_MAX) bad_size(text, "too large");
  }
  unsigned __int128 frac = 0, frac_den = 1;
  size_t n_frac = 0;
  if (i < e && text[i] == '.') {
    ++i;
    for (; i < e && std::isdigit(static_cast<unsigned char>(text[i])); ++i, ++n_frac) {
      if (n_frac < 18) {  // more digits than that cannot change a byte count
        frac = frac * 10 + unsigned(text[i] - '0');
        frac_den *= 10;
      }
    }
  }
  if (n_whole + n_frac == 0) bad_size(text, "no number");

  // Unit: optional spaces, then k/m/g/t (or nothing), then optional "b" or "ib".
  while (i < e && std::isspace(static_cast<unsigned char>(text[i]))) ++i;
  const std::string unit = lower(text.substr(i, e - i));
  static const std::pair<const char*, int> kUnits[] = {
      {"", 0},   {"b", 0},   {"k", 1}, {"kb", 1}, {"kib", 1}, {"m", 2},
      {"mb", 2}, {"mib", 2}, {"g", 3}, {"gb", 3}, {"gib", 3}, {"t", 4},
      {"tb", 4}, {"tib", 4}, {"p", 5}, {"pb", 5}, {"pib", 5}};
  int power = -1;
  for (const auto& u : kUnits) {
    if (unit == u.first) power = u.second;
  }
  if (power < 0) bad_size(text, "unknown unit '" + unit + "'");

  unsigned __int128 mult = 1;
  for (int p = 0; p < power; ++p) mult *= 1024;
  const unsigned __int128 bytes = whole * mult + frac * mult / frac_den;
  if (bytes > UINT64_MAX) bad_size(text, "too large");
  return static_cast<uint64_t>(bytes);
}

uint64_t default_memory_budget() {
  if (const char* env = std::getenv("MESHPIPE_MEMORY_BUDGET"); env && *env) {
    uint64_t b = 0;
    try {
      b = parse_memory_size(env);
    } catch (const InvalidArgument& e) {
      throw InvalidArgument(std::string("MESHPIPE_MEMORY_BUDGET: ") + e.what());
    }
    if (b == 0) throw InvalidArgument("MESHPIPE_MEMORY_BUDGET: the budget must not be 0");
    return b;
  }
  uint64_t available = 0;
  std::ifstream in("/proc/meminfo");
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string key, unit;
    uint64_t value = 0;
    if (ls >> key >> value && key == "MemAvailable:") {
      ls >> unit;
      available = lower(unit) == "kb" ? value * 1024 : value;
      break;
    }
  }
  if (available == 0) {  // no /proc/meminfo (or an old kernel): free physical pages
    const long pages = sysconf(_SC_AVPHYS_PAGES), page = sysconf(_SC_PAGESIZE);
    if (pages > 0 && page > 0) available = uint64_t(pages) * uint64_t(page);
  }
  return std::max(available / 2, kMinDefaultBudget);
}

// ------------------------------------------------------------------------------ MemoryBudget

MemoryBudget::MemoryBudget(uint64_t total) : total_(total == 0 ? default_memory_budget() : total) {}

MemoryBudget::~MemoryBudget() = default;

uint64_t MemoryBudget::total_locked() const {
  uint64_t t = total_;
  for (const auto& c : caps_) t = std::min(t, c.second);
  return t;
}

uint64_t MemoryBudget::share_locked() const {
  const double t = double(total_locked());
  const double free = t > double(work_) ? t - double(work_) : 0.0;
  return static_cast<uint64_t>(std::clamp(free, t * kCacheFloor, t * kCacheCeiling));
}

uint64_t MemoryBudget::total() const {
  std::lock_guard<std::mutex> lk(mutex_);
  return total_locked();
}

uint64_t MemoryBudget::work_available() const {
  std::lock_guard<std::mutex> lk(mutex_);
  const uint64_t share = static_cast<uint64_t>(double(total_locked()) * kWorkShare);
  return share > work_ ? share - work_ : 0;
}

uint64_t MemoryBudget::elastic_share() const {
  std::lock_guard<std::mutex> lk(mutex_);
  return share_locked();
}

void MemoryBudget::notify(std::unique_lock<std::mutex>& lk) {
  lk.unlock();
  // The share is read again under notify_mutex_, so that the last call always carries the
  // share as it is now, whatever order concurrent changes come in.
  std::lock_guard<std::mutex> order(notify_mutex_);
  std::function<void(uint64_t)> fn;
  uint64_t share = 0;
  {
    std::lock_guard<std::mutex> g(mutex_);
    if (!on_share_) return;
    share = share_locked();
    if (share == told_share_) return;
    told_share_ = share;
    fn = on_share_;
  }
  fn(share);
}

MemoryBudget::Lease MemoryBudget::lease(const std::string& name, uint64_t bytes) {
  return grant(name, bytes, bytes, true);
}

MemoryBudget::Lease MemoryBudget::lease_up_to(const std::string& name, uint64_t want,
                                              uint64_t at_least) {
  return grant(name, want, at_least, false);
}

MemoryBudget::Lease MemoryBudget::grant(const std::string& name, uint64_t want, uint64_t at_least,
                                        bool exact) {
  Lease l;
  std::unique_lock<std::mutex> lk(mutex_);  // (the check and the grant under one lock)
  const uint64_t share = static_cast<uint64_t>(double(total_locked()) * kWorkShare);
  const uint64_t avail = share > work_ ? share - work_ : 0;
  if (exact && want > avail)
    throw BudgetError(name + ": " + std::to_string(want >> 20) +
                      " MiB of working memory do not fit the memory budget of " +
                      std::to_string(total_locked() >> 20) + " MiB (" +
                      std::to_string(avail >> 20) +
                      " MiB left for working memory); give it more memory");
  l.bytes_ = std::max(at_least, std::min(want, avail));
  l.name_ = name;
  l.budget_ = this;
  work_ += l.bytes_;
  peak_work_ = std::max(peak_work_, work_);
  leases_.emplace_back(name, l.bytes_);
  notify(lk);
  return l;
}

void MemoryBudget::give_back(const std::string& name, uint64_t bytes) noexcept {
  std::unique_lock<std::mutex> lk(mutex_);
  work_ -= std::min(work_, bytes);
  for (auto it = leases_.begin(); it != leases_.end(); ++it) {
    if (it->first == name && it->second == bytes) {
      leases_.erase(it);
      break;
    }
  }
  try {
    notify(lk);  // a larger share: the cache evicts nothing, so nothing can fail
  } catch (...) {
  }
}

void MemoryBudget::set_elastic(std::function<void(uint64_t)> on_share) {
  std::unique_lock<std::mutex> lk(mutex_);
  on_share_ = std::move(on_share);
  told_share_ = 0;
  notify(lk);
}

void MemoryBudget::clear_elastic() {
  std::lock_guard<std::mutex> order(notify_mutex_);  // no callback runs after this returns
  std::lock_guard<std::mutex> lk(mutex_);
  on_share_ = nullptr;
}

MemoryBudget::Cap MemoryBudget::cap(uint64_t bytes) {
  Cap c;
  if (bytes == 0) return c;
  std::unique_lock<std::mutex> lk(mutex_);
  c.budget_ = this;
  c.id_ = next_cap_++;
  caps_.emplace_back(c.id_, bytes);
  notify(lk);
  return c;
}

void MemoryBudget::drop_cap(uint64_t id) noexcept {
  std::unique_lock<std::mutex> lk(mutex_);
  caps_.erase(
      std::remove_if(caps_.begin(), caps_.end(), [&](const auto& c) { return c.first == id; }),
      caps_.end());
  try {
    notify(lk);  // a larger share, as in give_back
  } catch (...) {
  }
}

std::vector<std::pair<std::string, uint64_t>> MemoryBudget::leases() const {
  std::lock_guard<std::mutex> lk(mutex_);
  return leases_;
}

uint64_t MemoryBudget::peak_work() const {
  std::lock_guard<std::mutex> lk(mutex_);
  return peak_work_;
}

MemoryBudget::Lease::Lease(Lease&& o) noexcept
    : budget_(o.budget_), name_(std::move(o.name_)), bytes_(o.bytes_) {
  o.budget_ = nullptr;
  o.bytes_ = 0;
}

MemoryBudget::Lease& MemoryBudget::Lease::operator=(Lease&& o) noexcept {
  if (this != &o) {
    release();
    budget_ = o.budget_;
    name_ = std::move(o.name_);
    bytes_ = o.bytes_;
    o.budget_ = nullptr;
    o.bytes_ = 0;
  }
  return *this;
}

MemoryBudget::Lease::~Lease() {
  release();
}

void MemoryBudget::Lease::release() {
  if (budget_) budget_->give_back(name_, bytes_);
  budget_ = nullptr;
  bytes_ = 0;
}

MemoryBudget::Cap::Cap(Cap&& o) noexcept : budget_(o.budget_), id_(o.id_) {
  o.budget_ = nullptr;
}

MemoryBudget::Cap& MemoryBudget::Cap::operator=(Cap&& o) noexcept {
  if (this != &o) {
    if (budget_) budget_->drop_cap(id_);
    budget_ = o.budget_;
    id_ = o.id_;
    o.budget_ = nullptr;
  }
  return *this;
}

MemoryBudget::Cap::~Cap() {
  if (budget_) budget_->drop_cap(id_);
}

}  // namespace meshpipe
