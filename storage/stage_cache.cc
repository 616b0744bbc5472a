#include "storage/stage_cache.h"

#include <algorithm>

#include <openssl/evp.h>
#include <sqlite3.h>

#include "storage/sqlite_util.h"

#include "absl/strings/str_cat.h"
#include "spdlog/spdlog.h"

namespace gaga {

std::string Sha256Hex(std::string_view data) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(data.data(), data.size(), digest, &len, EVP_sha256(), nullptr);
  static const char* kHex = "0123456789abcdef";
  std::string out;
  out.reserve(2 * len);
  for (unsigned int i = 0; i < len; ++i) {
    out.push_back(kHex[digest[i] >> 4]);
    out.push_back(kHex[digest[i] & 15]);
  }
  return out;
}

namespace {

using sqlite::Stmt;

absl::Status SqlError(sqlite3* db, const char* what) { return sqlite::LastError(db, absl::StrCat("cache: ", what)); }

}  // namespace

absl::StatusOr<std::unique_ptr<StageCache>> StageCache::Open(const std::string& path, const CacheOptions& options) {
  absl::StatusOr<sqlite3*> db = sqlite::Open(path, "cache", options.busy_timeout_ms, options.read_only);
  if (!db.ok()) return db.status();
  std::unique_ptr<StageCache> cache(new StageCache(*db, options));
  if (options.read_only || sqlite::ReadOnly(*db)) {
    // Reads only: no schema to create (a file without the cache tables has no entries).
    const std::string pragmas = absl::StrCat("PRAGMA mmap_size=", options.mmap_bytes, "; PRAGMA foreign_keys=ON;");
    if (absl::Status s = cache->Exec(pragmas.c_str()); !s.ok()) return s;
    return cache;
  }
  // page_size takes effect only before the first table is created.
  const std::string pragmas = absl::StrCat(
      "PRAGMA page_size=16384; PRAGMA journal_mode=WAL; PRAGMA synchronous=NORMAL; PRAGMA mmap_size=",
      options.mmap_bytes, "; PRAGMA secure_delete=OFF; PRAGMA foreign_keys=ON;");
  if (absl::Status s = cache->Exec(pragmas.c_str()); !s.ok()) return s;
  if (absl::Status s = cache->Exec(
          "CREATE TABLE IF NOT EXISTS stage_blobs ("
          "  key TEXT PRIMARY KEY,"
          "  stage TEXT NOT NULL,"
          "  parent TEXT REFERENCES stage_blobs(key) ON DELETE CASCADE,"
          "  bytes INTEGER NOT NULL,"
          "  sha256 TEXT NOT NULL,"
          "  last_used INTEGER NOT NULL);"
          // The blob lives in its own table, in parts (part 0, 1, ...), so
          // that touching last_used does not rewrite a 100 MB record, and a
          // blob may exceed SQLite's value limit.
          "CREATE TABLE IF NOT EXISTS stage_parts ("
          "  key TEXT NOT NULL REFERENCES stage_blobs(key) ON DELETE CASCADE,"
          "  part INTEGER NOT NULL,"
          "  data BLOB NOT NULL,"
          "  PRIMARY KEY(key, part));"
          "CREATE INDEX IF NOT EXISTS stage_blobs_lru ON stage_blobs(last_used);"
          "CREATE INDEX IF NOT EXISTS stage_blobs_parent ON stage_blobs(parent);"
          "CREATE TABLE IF NOT EXISTS stage_counters ("
          "  stage TEXT PRIMARY KEY, hits INTEGER NOT NULL DEFAULT 0, misses INTEGER NOT NULL DEFAULT 0);");
      !s.ok()) {
    return s;
  }
  // The layout before parts kept each blob in one stage_data row.
  bool old_layout = false;
  {
    Stmt st(*db, "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'stage_data'");
    old_layout = st.ok() && st.Step() == SQLITE_ROW;
  }
  if (old_layout) {
    spdlog::warn("cache: {} has the one-row-per-blob layout; its stage entries are dropped and recomputed on demand",
                 path);
    if (absl::Status s = cache->Exec("BEGIN IMMEDIATE; DELETE FROM stage_blobs; DROP TABLE stage_data; COMMIT;");
        !s.ok()) {
      return s;
    }
  }
  return cache;
}

StageCache::~StageCache() { sqlite3_close(db_); }

absl::Status StageCache::Exec(const char* sql) { return sqlite::Exec(db_, sql, "cache"); }

absl::Status StageCache::CountLocked(const std::string& stage, bool hit) {
  Stmt st(db_, hit ? "INSERT INTO stage_counters(stage, hits) VALUES(?1, 1) "
                     "ON CONFLICT(stage) DO UPDATE SET hits = hits + 1"
                   : "INSERT INTO stage_counters(stage, misses) VALUES(?1, 1) "
                     "ON CONFLICT(stage) DO UPDATE SET misses = misses + 1");
  if (!st.ok()) return SqlError(db_, "count");
  st.Text(1, stage);
  if (st.Step() != SQLITE_DONE) return SqlError(db_, "count");
  return absl::OkStatus();
}

absl::StatusOr<std::optional<std::string>> StageCache::Get(const std::string& stage, const std::string& key) {
  std::lock_guard lock(mu_);
  std::optional<std::string> blob;
  std::string stored_sha;
  int64_t n = 0;
  {
    Stmt st(db_, "SELECT sha256, bytes FROM stage_blobs WHERE key = ?1 AND stage = ?2");
    if (!st.ok()) return SqlError(db_, "get");
    st.Text(1, key);
    st.Text(2, stage);
    if (st.Step() == SQLITE_ROW) {
      stored_sha = st.ColText(0);
      n = sqlite3_column_int64(st.get(), 1);
      blob.emplace(static_cast<size_t>(std::max<int64_t>(0, n)), '\0');
    }
  }
  if (blob) {
    // The parts in order, through incremental I/O straight into the result
    // buffer (no intermediate copy of a 100 MB value). Missing, extra or
    // wrongly sized parts leave the total short or long: corrupt.
    Stmt parts(db_, "SELECT rowid FROM stage_parts WHERE key = ?1 ORDER BY part");
    if (!parts.ok()) return SqlError(db_, "get");
    parts.Text(1, key);
    int64_t at = 0;
    while (parts.Step() == SQLITE_ROW) {
      const int64_t rowid = sqlite3_column_int64(parts.get(), 0);
      sqlite3_blob* handle = nullptr;
      if (sqlite3_blob_open(db_, "main", "stage_parts", "data", rowid, 0, &handle) != SQLITE_OK) {
        sqlite3_blob_close(handle);
        return SqlError(db_, "get blob");
      }
      const int64_t len = sqlite3_blob_bytes(handle);
      int rc = SQLITE_OK;
      if (at + len <= n) rc = sqlite3_blob_read(handle, blob->data() + at, static_cast<int>(len), 0);
      sqlite3_blob_close(handle);
      if (rc != SQLITE_OK) return SqlError(db_, "read blob");
      at += len;
      if (at > n) break;
    }
    if (at != n) stored_sha.clear();  // length mismatch: treat as corrupt
  }
  if (blob && Sha256Hex(*blob) != stored_sha) {
    spdlog::warn("cache: {} entry {} failed its checksum; dropped and recomputed", stage, key.substr(0, 12));
    Stmt del(db_, "DELETE FROM stage_blobs WHERE key = ?1");
    del.Text(1, key);
    del.Step();
    blob.reset();
  }
  if (blob) {
    Stmt touch(db_, "UPDATE stage_blobs SET last_used = (SELECT COALESCE(MAX(last_used), 0) + 1 FROM stage_blobs) "
                    "WHERE key = ?1");
    touch.Text(1, key);
    touch.Step();
  }
  // The use clock and the counters are best effort: a read is served on a
  // disk that takes no writes (full or read-only).
  if (absl::Status s = CountLocked(stage, blob.has_value()); !s.ok()) {
    spdlog::debug("cache: {} counter not updated: {}", stage, s.ToString());
  }
  return blob;
}

absl::Status StageCache::Put(const std::string& stage, const std::string& key, const std::string& parent_key,
                             std::string_view blob) {
  std::lock_guard lock(mu_);
  if (options_.max_blob_bytes > 0 && static_cast<int64_t>(blob.size()) > options_.max_blob_bytes) {
    return absl::ResourceExhaustedError(absl::StrCat("cache: put: the ", stage, " blob is ", blob.size(),
                                                     " bytes, over the cache's limit of ", options_.max_blob_bytes,
                                                     " bytes a blob"));
  }
  // Parts no larger than SQLite binds as one value.
  const int64_t part_bytes =
      std::max<int64_t>(1, std::min<int64_t>(options_.part_bytes, sqlite3_limit(db_, SQLITE_LIMIT_LENGTH, -1)));
  // Hashed before taking the write lock (seconds for a GB-sized space).
  const std::string sha = Sha256Hex(blob);
  if (absl::Status s = Exec("BEGIN IMMEDIATE"); !s.ok()) return s;
  {
    // Replacing an entry removes its old blob and its dependents first.
    Stmt del(db_, "DELETE FROM stage_blobs WHERE key = ?1");
    del.Text(1, key);
    if (del.Step() != SQLITE_DONE) {
      (void)Exec("ROLLBACK");
      return SqlError(db_, "put");
    }
  }
  Stmt st(db_, "INSERT INTO stage_blobs(key, stage, parent, bytes, sha256, last_used) "
               "VALUES(?1, ?2, ?3, ?4, ?5, (SELECT COALESCE(MAX(last_used), 0) + 1 FROM stage_blobs))");
  if (!st.ok()) {
    (void)Exec("ROLLBACK");
    return SqlError(db_, "put");
  }
  st.Text(1, key);
  st.Text(2, stage);
  if (parent_key.empty()) {
    st.Null(3);
  } else {
    st.Text(3, parent_key);
  }
  st.Int(4, static_cast<int64_t>(blob.size()));
  st.Text(5, sha);
  if (st.Step() != SQLITE_DONE) {
    const absl::Status err = SqlError(db_, "put (is the parent entry present?)");
    (void)Exec("ROLLBACK");
    return err;
  }
  Stmt data(db_, "INSERT INTO stage_parts(key, part, data) VALUES(?1, ?2, ?3)");
  for (int64_t part = 0; part * part_bytes < static_cast<int64_t>(blob.size()); ++part) {
    data.Reset();
    data.Text(1, key);
    data.Int(2, part);
    data.BlobNoCopy(3, blob.substr(static_cast<size_t>(part * part_bytes), static_cast<size_t>(part_bytes)));
    if (data.Step() != SQLITE_DONE) {
      const absl::Status err = SqlError(db_, "put blob");
      (void)Exec("ROLLBACK");
      return err;
    }
  }
  if (absl::Status s = EvictLocked(key); !s.ok()) {
    (void)Exec("ROLLBACK");
    return s;
  }
  if (absl::Status s = Exec("COMMIT"); !s.ok()) {
    if (!sqlite3_get_autocommit(db_)) (void)Exec("ROLLBACK");
    return s;
  }
  // Move a large blob out of the WAL into the main file now, so that reads do
  // not walk the WAL index page by page (best effort; readers may hold it).
  if (blob.size() > (size_t{8} << 20)) (void)Exec("PRAGMA wal_checkpoint(PASSIVE)");
  return absl::OkStatus();
}

absl::Status StageCache::EvictLocked(const std::string& keep_key) {
  while (true) {
    int64_t total = 0;
    {
      Stmt st(db_, "SELECT COALESCE(SUM(bytes), 0) FROM stage_blobs");
      if (!st.ok() || st.Step() != SQLITE_ROW) return SqlError(db_, "evict");
      total = sqlite3_column_int64(st.get(), 0);
    }
    if (total <= options_.max_bytes) return absl::OkStatus();
    // The least recently used entry that is neither the new one nor its ancestor.
    Stmt victim(db_, "SELECT key FROM stage_blobs WHERE key != ?1 AND key NOT IN "
                     "(SELECT parent FROM stage_blobs WHERE key = ?1 AND parent IS NOT NULL) "
                     "ORDER BY last_used LIMIT 1");
    victim.Text(1, keep_key);
    if (!victim.ok() || victim.Step() != SQLITE_ROW) return absl::OkStatus();  // nothing else to evict
    const std::string key(reinterpret_cast<const char*>(sqlite3_column_text(victim.get(), 0)));
    Stmt del(db_, "DELETE FROM stage_blobs WHERE key = ?1");
    del.Text(1, key);
    if (del.Step() != SQLITE_DONE) return SqlError(db_, "evict");
  }
}

absl::StatusOr<bool> StageCache::Erase(const std::string& key) {
  std::lock_guard lock(mu_);
  Stmt del(db_, "DELETE FROM stage_blobs WHERE key = ?1");
  del.Text(1, key);
  if (del.Step() != SQLITE_DONE) return SqlError(db_, "erase");
  return sqlite3_changes(db_) > 0;
}

absl::Status StageCache::Clear() {
  std::lock_guard lock(mu_);
  return Exec("DELETE FROM stage_blobs");
}

absl::StatusOr<std::map<std::string, StageCounters>> StageCache::Stats() {
  std::lock_guard lock(mu_);
  std::map<std::string, StageCounters> out;
  {
    Stmt st(db_, "SELECT stage, COUNT(*), COALESCE(SUM(bytes), 0) FROM stage_blobs GROUP BY stage");
    if (!st.ok()) return SqlError(db_, "stats");
    while (st.Step() == SQLITE_ROW) {
      StageCounters& c = out[reinterpret_cast<const char*>(sqlite3_column_text(st.get(), 0))];
      c.entries = sqlite3_column_int64(st.get(), 1);
      c.bytes = sqlite3_column_int64(st.get(), 2);
    }
  }
  Stmt st(db_, "SELECT stage, hits, misses FROM stage_counters");
  if (!st.ok()) return SqlError(db_, "stats");
  while (st.Step() == SQLITE_ROW) {
    StageCounters& c = out[reinterpret_cast<const char*>(sqlite3_column_text(st.get(), 0))];
    c.hits = sqlite3_column_int64(st.get(), 1);
    c.misses = sqlite3_column_int64(st.get(), 2);
  }
  return out;
}

}  // namespace gaga
