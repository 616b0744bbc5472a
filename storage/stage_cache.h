// The SQLite stage cache (§13): explored and constrained spaces as blobs,
// keyed by SHA-256 hex digests of their canonical inputs (core/stage_keys.h).
//
//   - A blob is stored in parts of at most CacheOptions::part_bytes (rows of
//     stage_parts), so a space over SQLite's 1e9-byte value limit is cached
//     too (the reptile's explored space at 5 deg is about 1.4 GB).
//   - Each blob carries its SHA-256; a blob whose checksum does not match is
//     dropped (with a warning) and reported as a miss, so the caller recomputes.
//   - An entry may name the entry it was derived from (organize -> explore);
//     evicting or dropping a parent removes its dependents (foreign key
//     ON DELETE CASCADE), so a dependent is never served without its parent.
//   - LRU eviction under a byte cap, by a logical use clock.
//   - Errors name a fault of the disk (full, read-only, I/O) with its
//     canonical code (storage/sqlite_util.h).
//   - SQLite set up for large blobs: page_size 16384 before the first table,
//     WAL, synchronous=NORMAL, mmap_size, busy_timeout, secure_delete off,
//     BEGIN IMMEDIATE for writes.
//
// Thread safety: all methods are thread-safe (one connection behind a mutex).
#ifndef GAGA_STORAGE_STAGE_CACHE_H_
#define GAGA_STORAGE_STAGE_CACHE_H_

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "storage/stage_store.h"

struct sqlite3;

namespace gaga {

// SHA-256 of `data` as 64 lower-case hex digits.
std::string Sha256Hex(std::string_view data);

struct CacheOptions {
  int64_t max_bytes = int64_t{8} << 30;  // eviction cap on the sum of blob sizes
  int64_t mmap_bytes = int64_t{1} << 30;
  int busy_timeout_ms = 5000;
  // Largest blob Put stores (bytes); 0: no limit.
  int64_t max_blob_bytes = 0;
  // Size of the parts a blob is stored in (bytes); at most SQLite's value
  // limit (SQLITE_MAX_LENGTH, 1e9 bytes in Debian's build), which a larger
  // value is clamped to.
  int64_t part_bytes = int64_t{256} << 20;
  // Open an existing file for reading only (SQLITE_OPEN_READONLY): Get serves
  // what is stored, Put fails UNAVAILABLE (a job then goes on uncached).
  bool read_only = false;
};

struct StageCounters {
  int64_t entries = 0, bytes = 0, hits = 0, misses = 0;
};

class StageCache : public StageStore {
 public:
  // Opens (creating if needed) the cache tables in the SQLite file at `path`.
  // A file of the one-row-per-blob layout (before parts) has its entries
  // dropped (they are recomputed on demand), with a warning.
  static absl::StatusOr<std::unique_ptr<StageCache>> Open(const std::string& path, const CacheOptions& options = {});
  ~StageCache() override;
  StageCache(const StageCache&) = delete;
  StageCache& operator=(const StageCache&) = delete;

  // The blob stored under `key`, or nullopt on a miss (absent, or dropped for
  // a bad checksum). Counts a hit or a miss for `stage` and marks the entry
  // used, best effort: on a disk that takes no writes the blob is still served.
  absl::StatusOr<std::optional<std::string>> Get(const std::string& stage, const std::string& key) override;
  // Stores a blob (replacing any under the same key), then evicts least
  // recently used entries until the cap holds (never the new entry itself).
  // `parent_key` may be empty; otherwise it must be present.
  // RESOURCE_EXHAUSTED, and nothing changes, when the blob is larger than
  // CacheOptions::max_blob_bytes.
  absl::Status Put(const std::string& stage, const std::string& key, const std::string& parent_key,
                   std::string_view blob) override;
  // Removes one entry and its dependents; true if it existed.
  absl::StatusOr<bool> Erase(const std::string& key) override;
  // Removes everything.
  absl::Status Clear();
  // Per-stage entries, bytes, hits and misses (hits and misses persist).
  absl::StatusOr<std::map<std::string, StageCounters>> Stats();

  sqlite3* db() { return db_; }  // for tests and the backup command

 private:
  StageCache(sqlite3* db, CacheOptions options) : db_(db), options_(options) {}
  absl::Status Exec(const char* sql);
  absl::Status EvictLocked(const std::string& keep_key);
  absl::Status CountLocked(const std::string& stage, bool hit);

  std::mutex mu_;
  sqlite3* db_;
  CacheOptions options_;
};

}  // namespace gaga

#endif  // GAGA_STORAGE_STAGE_CACHE_H_
