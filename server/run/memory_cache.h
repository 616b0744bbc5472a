// Decoded stage outputs kept in memory between the jobs of one server, in
// front of the SQLite stage cache: the children of a study (and any job
// after another on the same model) share one explored space instead of
// reading and decoding hundreds of MB each. Entries are immutable and shared
// (shared_ptr to const).
//
// The budget counts every entry this cache has seen that is still in
// memory: those kept here, and those too large to keep (over the whole
// budget) while a job holds them (a Get finds those too, rather than have a
// second copy decoded). Once the total exceeds the budget, the kept entries
// no job holds go, least recently used first; an entry a job holds stays
// (dropping it would free nothing, and the job's siblings want it), so the
// total exceeds the budget by at most what running jobs hold.
//
// Thread-safe. Units: bytes.
#ifndef GAGA_SERVER_MEMORY_CACHE_H_
#define GAGA_SERVER_MEMORY_CACHE_H_

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

namespace gaga {

class MemoryCache {
 public:
  explicit MemoryCache(size_t budget_bytes) : budget_(budget_bytes) {}

  // The entry under `key` (a stage cache key), or null. T must be the type
  // it was put with (keys are per stage kind, so they are). An entry too
  // large to keep is returned while a job holds it.
  template <typename T>
  std::shared_ptr<const T> Get(const std::string& key) {
    std::lock_guard lock(mu_);
    PruneLocked();
    std::shared_ptr<const T> out;
    if (auto it = entries_.find(key); it != entries_.end()) {
      it->second.used = ++clock_;
      out = std::static_pointer_cast<const T>(it->second.value);
    } else if (auto h = held_.find(key); h != held_.end()) {
      out = std::static_pointer_cast<const T>(h->second.value.lock());
    }
    EvictLocked();  // entries let go since the last call may go now
    return out;
  }

  // Keeps `value` (about `bytes` large) under `key`, dropping entries beyond
  // the budget (see above).
  template <typename T>
  void Put(const std::string& key, std::shared_ptr<const T> value, size_t bytes) {
    if (!value) return;
    std::lock_guard lock(mu_);
    PruneLocked();
    DropLocked(key);
    if (bytes > budget_) {  // not kept; counted and found while a job holds it
      held_[key] = Held{std::static_pointer_cast<const void>(std::move(value)), bytes};
      held_bytes_ += bytes;
      return;
    }
    entries_[key] = {std::static_pointer_cast<const void>(std::move(value)), bytes, ++clock_};
    total_ += bytes;
    EvictLocked();
  }

  // Bytes counted against the budget: kept entries, and held ones too large to keep.
  size_t bytes() {
    std::lock_guard lock(mu_);
    PruneLocked();
    return total_ + held_bytes_;
  }
  // Bytes of the entries kept here.
  size_t kept_bytes() {
    std::lock_guard lock(mu_);
    return total_;
  }

 private:
  struct Entry {
    std::shared_ptr<const void> value;
    size_t bytes = 0;
    uint64_t used = 0;
  };
  struct Held {
    std::weak_ptr<const void> value;
    size_t bytes = 0;
  };
  // Forgets dropped entries nobody holds any more.
  void PruneLocked() {
    for (auto it = held_.begin(); it != held_.end();) {
      if (it->second.value.expired()) {
        held_bytes_ -= it->second.bytes;
        it = held_.erase(it);
      } else {
        ++it;
      }
    }
  }
  // Removes `key` (kept or held) from the count.
  void DropLocked(const std::string& key) {
    if (auto it = entries_.find(key); it != entries_.end()) {
      total_ -= it->second.bytes;
      entries_.erase(it);
    }
    if (auto h = held_.find(key); h != held_.end()) {
      held_bytes_ -= h->second.bytes;
      held_.erase(h);
    }
  }
  // Drops the least recently used kept entry no job holds (only this cache
  // owns it) while the total exceeds the budget.
  void EvictLocked() {
    while (total_ + held_bytes_ > budget_) {
      auto victim = entries_.end();
      for (auto it = entries_.begin(); it != entries_.end(); ++it) {
        if (it->second.value.use_count() != 1) continue;
        if (victim == entries_.end() || it->second.used < victim->second.used) victim = it;
      }
      if (victim == entries_.end()) return;  // every kept entry is held
      total_ -= victim->second.bytes;
      entries_.erase(victim);
    }
  }

  std::mutex mu_;
  const size_t budget_;
  size_t total_ = 0, held_bytes_ = 0;
  uint64_t clock_ = 0;
  std::map<std::string, Entry> entries_;
  std::map<std::string, Held> held_;
};

}  // namespace gaga

#endif  // GAGA_SERVER_MEMORY_CACHE_H_
