// The SQLite stage cache against a real database file: round trips, checksum
// failures, LRU eviction, dependent entries, key canonicality, and reuse of
// cached spaces by whole jobs.
#include "storage/stage_cache.h"

#include <sqlite3.h>

#include <algorithm>
#include <random>

#include <gtest/gtest.h>

#include "core/pipeline.h"
#include "core/stage_keys.h"
#include "server/run/job_runner.h"
#include "server/spec/job_spec.h"
#include "server/spec/model_io.h"
#include "storage/space_codec.h"
#include "tests/storage/sqlite_file.h"
#include "tests/storage/temp_db.h"

namespace gaga {
namespace {

constexpr char kDbStem[] = "gaga_stage_cache_test";
// A cap on the cached bytes that two 100,000-byte blobs fit under, and not three.
constexpr int64_t kCapBytes = 250000;

std::string Blob(size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::string s(n, '\0');
  for (char& c : s) c = static_cast<char>(rng());
  return s;
}

int64_t PragmaInt(sqlite3* db, const char* sql) {
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, sql, -1, &st, nullptr);
  int64_t v = -1;
  if (sqlite3_step(st) == SQLITE_ROW) v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  return v;
}

TEST(StageCache, RoundTripCountsHitsAndMissesAndUsesLargeBlobSettings) {
  const TempDbFile tmp(kDbStem);
  auto cache = StageCache::Open(tmp.path());
  ASSERT_TRUE(cache.ok()) << cache.status();
  EXPECT_EQ(PragmaInt((*cache)->db(), "PRAGMA page_size"), 16384);
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2((*cache)->db(), "PRAGMA journal_mode", -1, &st, nullptr);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(st, 0)), "wal");
  sqlite3_finalize(st);

  const std::string a = Blob(1 << 20, 1);
  EXPECT_FALSE((*(*cache)->Get("explore", "k1")).has_value());
  ASSERT_TRUE((*cache)->Put("explore", "k1", "", a).ok());
  auto got = (*cache)->Get("explore", "k1");
  ASSERT_TRUE(got.ok() && got->has_value());
  EXPECT_EQ(**got, a);
  // The stage is part of the lookup.
  EXPECT_FALSE((*(*cache)->Get("organize", "k1")).has_value());
  auto stats = *(*cache)->Stats();
  EXPECT_EQ(stats["explore"].entries, 1);
  EXPECT_EQ(stats["explore"].bytes, 1 << 20);
  EXPECT_EQ(stats["explore"].hits, 1);
  EXPECT_EQ(stats["explore"].misses, 1);
  EXPECT_EQ(stats["organize"].misses, 1);
  // Entries and counters survive reopening the file.
  cache->reset();
  auto reopened = StageCache::Open(tmp.path());
  ASSERT_TRUE(reopened.ok());
  EXPECT_EQ(*(*(*reopened)->Get("explore", "k1")), a);
  EXPECT_EQ((*(*reopened)->Stats())["explore"].hits, 2);
}

TEST(StageCache, ACorruptedBlobIsDetectedDroppedAndReportedAsAMiss) {
  const TempDbFile tmp(kDbStem);
  auto cache = *StageCache::Open(tmp.path());
  ASSERT_TRUE(cache->Put("explore", "k", "", Blob(50000, 2)).ok());
  ASSERT_TRUE(cache->Put("organize", "child", "k", Blob(1000, 3)).ok());
  // Flip bytes in the stored blob behind the cache's back.
  ASSERT_EQ(sqlite3_exec(cache->db(), "UPDATE stage_parts SET data = zeroblob(50000) WHERE key = 'k'", nullptr, nullptr,
                         nullptr),
            SQLITE_OK);
  auto got = cache->Get("explore", "k");
  ASSERT_TRUE(got.ok());
  EXPECT_FALSE(got->has_value());
  // Dropped, with its dependent.
  EXPECT_EQ(PragmaInt(cache->db(), "SELECT COUNT(*) FROM stage_blobs"), 0);
  EXPECT_FALSE((*cache->Get("organize", "child")).has_value());
}

// Blobs larger than a part span several rows and come back whole; a part
// lost or cut short is caught like a bad checksum.
TEST(StageCache, ABlobLargerThanAPartIsStoredInPartsAndReadBackWhole) {
  const TempDbFile tmp(kDbStem);
  CacheOptions opts;
  opts.part_bytes = 1000;
  auto cache = *StageCache::Open(tmp.path(), opts);
  struct Case {
    const char* key;
    size_t bytes;
    int64_t parts;
  };
  const Case cases[] = {{"empty", 0, 0}, {"one", 999, 1}, {"exact", 3000, 3}, {"ragged", 10500, 11}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.key);
    const std::string blob = Blob(c.bytes, c.bytes + 7);
    ASSERT_TRUE(cache->Put("explore", c.key, "", blob).ok());
    const std::string count = std::string("SELECT COUNT(*) FROM stage_parts WHERE key = '") + c.key + "'";
    EXPECT_EQ(PragmaInt(cache->db(), count.c_str()), c.parts);
    const std::string longest = std::string("SELECT MAX(length(data)) FROM stage_parts WHERE key = '") + c.key + "'";
    if (c.parts > 0) {
      EXPECT_EQ(PragmaInt(cache->db(), longest.c_str()), static_cast<int64_t>(std::min<size_t>(c.bytes, 1000)));
    }
    const std::optional<std::string> back = *cache->Get("explore", c.key);
    ASSERT_TRUE(back.has_value());
    EXPECT_EQ(*back, blob);
  }
  // Replacing an entry leaves only the new blob's parts.
  const std::string shorter = Blob(1500, 9);
  ASSERT_TRUE(cache->Put("explore", "ragged", "", shorter).ok());
  EXPECT_EQ(PragmaInt(cache->db(), "SELECT COUNT(*) FROM stage_parts WHERE key = 'ragged'"), 2);
  EXPECT_EQ(*(*cache->Get("explore", "ragged")), shorter);
  // A missing middle part, and a part cut short: misses, and dropped.
  ASSERT_EQ(sqlite3_exec(cache->db(), "DELETE FROM stage_parts WHERE key = 'exact' AND part = 1", nullptr, nullptr,
                         nullptr),
            SQLITE_OK);
  EXPECT_FALSE((*cache->Get("explore", "exact")).has_value());
  EXPECT_EQ(PragmaInt(cache->db(), "SELECT COUNT(*) FROM stage_blobs WHERE key = 'exact'"), 0);
  EXPECT_EQ(PragmaInt(cache->db(), "SELECT COUNT(*) FROM stage_parts WHERE key = 'exact'"), 0);
  ASSERT_EQ(sqlite3_exec(cache->db(), "UPDATE stage_parts SET data = zeroblob(10) WHERE key = 'ragged' AND part = 0",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  EXPECT_FALSE((*cache->Get("explore", "ragged")).has_value());
  EXPECT_EQ(*(*cache->Get("explore", "one")), Blob(999, 999 + 7));
}

// A file of the layout before parts (one stage_data row per blob) opens with
// its entries dropped, and then works.
TEST(StageCache, AFileOfTheOneRowLayoutOpensWithItsEntriesDropped) {
  const TempDbFile tmp(kDbStem);
  ASSERT_EQ(ExecSqlOnFile(tmp.path(),
                          "CREATE TABLE stage_blobs (key TEXT PRIMARY KEY, stage TEXT NOT NULL, parent TEXT, "
                          "bytes INTEGER NOT NULL, sha256 TEXT NOT NULL, last_used INTEGER NOT NULL);"
                          "CREATE TABLE stage_data (key TEXT PRIMARY KEY, data BLOB NOT NULL);"
                          "INSERT INTO stage_blobs VALUES('old', 'explore', NULL, 3, 'x', 1);"
                          "INSERT INTO stage_data VALUES('old', x'010203');"),
            SQLITE_OK);
  auto cache = StageCache::Open(tmp.path());
  ASSERT_TRUE(cache.ok()) << cache.status();
  EXPECT_EQ(PragmaInt((*cache)->db(), "SELECT COUNT(*) FROM sqlite_master WHERE name = 'stage_data'"), 0);
  EXPECT_FALSE((*(*cache)->Get("explore", "old")).has_value());
  ASSERT_TRUE((*cache)->Put("explore", "new", "", Blob(100, 1)).ok());
  EXPECT_EQ(*(*(*cache)->Get("explore", "new")), Blob(100, 1));
}

TEST(StageCache, LeastRecentlyUsedEntriesAreEvictedUnderTheCap) {
  const TempDbFile tmp(kDbStem);
  auto cache = *StageCache::Open(tmp.path(), {.max_bytes = kCapBytes});
  ASSERT_TRUE(cache->Put("explore", "a", "", Blob(100000, 1)).ok());
  ASSERT_TRUE(cache->Put("explore", "b", "", Blob(100000, 2)).ok());
  ASSERT_TRUE((*cache->Get("explore", "a")).has_value());  // a is now more recent than b
  ASSERT_TRUE(cache->Put("explore", "c", "", Blob(100000, 3)).ok());
  EXPECT_TRUE((*cache->Get("explore", "a")).has_value());
  EXPECT_FALSE((*cache->Get("explore", "b")).has_value());
  EXPECT_TRUE((*cache->Get("explore", "c")).has_value());
  EXPECT_LE((*cache->Stats())["explore"].bytes, kCapBytes);
}

TEST(StageCache, ABlobOverTheLimitIsRefusedAndChangesNothing) {
  const TempDbFile tmp(kDbStem);
  CacheOptions opts;
  opts.max_blob_bytes = 5000;
  auto cache = *StageCache::Open(tmp.path(), opts);
  const std::string kept = Blob(5000, 1);  // at the limit: stored
  ASSERT_TRUE(cache->Put("explore", "e1", "", kept).ok());
  const absl::Status too_big = cache->Put("explore", "e2", "", Blob(5001, 2));
  EXPECT_EQ(too_big.code(), absl::StatusCode::kResourceExhausted) << too_big;
  EXPECT_NE(too_big.message().find("5001 bytes"), std::string::npos) << too_big;
  EXPECT_FALSE((*cache->Get("explore", "e2")).has_value());
  // Replacing an entry with a blob over the limit keeps the old one.
  EXPECT_EQ(cache->Put("explore", "e1", "", Blob(6000, 3)).code(), absl::StatusCode::kResourceExhausted);
  const std::optional<std::string> back = *cache->Get("explore", "e1");
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(*back, kept);
  EXPECT_EQ((*cache->Stats())["explore"].entries, 1);
}

TEST(StageCache, AnEntryWhoseParentIsEvictedIsNeverServed) {
  const TempDbFile tmp(kDbStem);
  auto cache = *StageCache::Open(tmp.path(), {.max_bytes = kCapBytes});
  ASSERT_TRUE(cache->Put("explore", "e1", "", Blob(100000, 1)).ok());
  ASSERT_TRUE(cache->Put("organize", "o1", "e1", Blob(10000, 2)).ok());
  ASSERT_TRUE((*cache->Get("organize", "o1")).has_value());  // o1 recent, e1 old
  ASSERT_TRUE(cache->Put("explore", "e2", "", Blob(100000, 3)).ok());
  ASSERT_TRUE(cache->Put("explore", "e3", "", Blob(100000, 4)).ok());  // evicts e1 (LRU)
  EXPECT_FALSE((*cache->Get("explore", "e1")).has_value());
  EXPECT_FALSE((*cache->Get("organize", "o1")).has_value());
  // A put naming a missing parent is refused rather than stored orphaned.
  EXPECT_FALSE(cache->Put("organize", "o2", "nope", Blob(10, 5)).ok());
}

// A decoded explored space against the one encoded.
void ExpectSameSpace(const LimbSpace& back, const LimbSpace& sent) {
  EXPECT_EQ(back.positions_cm, sent.positions_cm);
  EXPECT_EQ(back.angles_rad, sent.angles_rad);
  EXPECT_EQ(back.grid.values, sent.grid.values);
  EXPECT_EQ(back.hip_height_cm, sent.hip_height_cm);
}

// A decoded constrained space's pairs, back flags and slices against the
// ones encoded.
void ExpectSamePairs(const ConstrainedSpace& back, const ConstrainedSpace& sent) {
  EXPECT_EQ(back.samples, sent.samples);
  EXPECT_EQ(back.siblings, sent.siblings);
  EXPECT_EQ(back.back, sent.back);
  EXPECT_EQ(back.slice_items, sent.slice_items);
}

TEST(SpaceCodec, ExploredAndConstrainedSpacesRoundTripAndTruncationIsDataLoss) {
  const Model m = *LoadModel("apatosaurus");
  LimbSpace space;
  ASSERT_TRUE(RunExploreStage(m.hind, {8.0, 5.0}, 2, {}, &space).ok());
  ConstrainedSpace cs;
  ASSERT_TRUE(RunOrganizeStage(m.hind, space, {}, 2, {}, &cs).ok());
  const std::string a = EncodeLimbSpace(space), b = EncodeConstrainedSpace(cs);
  LimbSpace space2;
  ConstrainedSpace cs2;
  ASSERT_TRUE(DecodeLimbSpace(a, &space2).ok());
  ASSERT_TRUE(DecodeConstrainedSpace(b, &cs2).ok());
  ExpectSameSpace(space2, space);
  ExpectSamePairs(cs2, cs);
  EXPECT_EQ(cs2.grid.nz, cs.grid.nz);
  EXPECT_EQ(EncodeConstrainedSpace(cs2), b);
  EXPECT_EQ(DecodeLimbSpace(a.substr(0, a.size() - 7), &space2).code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(DecodeConstrainedSpace(b.substr(0, 100), &cs2).code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(DecodeConstrainedSpace(a, &cs2).code(), absl::StatusCode::kDataLoss);  // wrong kind of blob
}

TEST(StageKeys, KeysChangeExactlyWhenTheStageInputsDo) {
  const Model m = *LoadModel("dog");
  const SamplingParams s5{5.0, 5.0};
  const std::string base = CanonicalExploreInputs(m.hind, s5);
  EXPECT_EQ(base, CanonicalExploreInputs(m.hind, s5));
  EXPECT_NE(base, CanonicalExploreInputs(m.hind, {4.0, 5.0}));
  EXPECT_NE(base, CanonicalExploreInputs(m.hind, {5.0, 5.0, SamplingRule::kDissertation}));
  EXPECT_NE(base, CanonicalExploreInputs(m.fore.value(), s5));
  Limb changed = m.hind;
  changed.joints[1].fdofs[0].max.r_deg[0] += 1e-9;  // any keyframe bit
  EXPECT_NE(base, CanonicalExploreInputs(changed, s5));
  Limb negzero = m.hind;
  negzero.joints[0].base.r_deg[0] = -0.0;  // -0 and +0 are the same input
  EXPECT_EQ(base, CanonicalExploreInputs(negzero, s5));
  OrganizeParams p;
  p.step_length_cm = 50;
  const std::string ok = CanonicalOrganizeInputs(p, "E");
  EXPECT_NE(ok, CanonicalOrganizeInputs(p, "F"));
  OrganizeParams q = p;
  q.threads = 7;  // not an input of the result
  EXPECT_EQ(ok, CanonicalOrganizeInputs(q, "E"));
  q.box_count = 51;
  EXPECT_NE(ok, CanonicalOrganizeInputs(q, "E"));
}

v1::JobResult RunSpec(const std::string& json, StageCache* cache) {
  auto spec = ParseJobSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status();
  auto job = ResolveJobSpec(*spec, false);
  EXPECT_TRUE(job.ok()) << job.status();
  auto out = RunJob(*job, {2, {}, cache});
  EXPECT_TRUE(out.ok()) << out.status();
  return out.ok() ? out->result : v1::JobResult{};
}

bool Cached(const v1::JobResult& r, const std::string& stage) {
  for (const auto& s : r.stages())
    if (s.stage() == stage) return s.cached();
  return false;
}

TEST(StageCache, GaOnlyChangesReuseBothSpacesAndOrganizeChangesReuseTheExploredOne) {
  const TempDbFile tmp(kDbStem);
  auto cache = *StageCache::Open(tmp.path());
  const std::string base = R"({"model": "apatosaurus", "explore": {"angular_resolution_deg": 6},
                              "ga": {"population": 100, "iterations": 50, "seed": 1}})";
  const v1::JobResult cold = RunSpec(base, cache.get());
  EXPECT_FALSE(Cached(cold, "explore"));
  EXPECT_FALSE(Cached(cold, "organize"));
  const v1::JobResult seed2 = RunSpec(R"({"model": "apatosaurus", "explore": {"angular_resolution_deg": 6},
                              "ga": {"population": 100, "iterations": 50, "seed": 2}})",
                                      cache.get());
  EXPECT_TRUE(Cached(seed2, "explore"));
  EXPECT_TRUE(Cached(seed2, "organize"));
  EXPECT_EQ(seed2.organize().constrained_count(), cold.organize().constrained_count());
  // The same spec again gives the same gait from the cached spaces.
  const v1::JobResult warm = RunSpec(base, cache.get());
  EXPECT_EQ(warm.gait().fitness(), cold.gait().fitness());
  const v1::JobResult boxes = RunSpec(R"({"model": "apatosaurus", "explore": {"angular_resolution_deg": 6},
                              "organize": {"box_count": 40}, "ga": {"population": 100, "iterations": 50}})",
                                      cache.get());
  EXPECT_TRUE(Cached(boxes, "explore"));
  EXPECT_FALSE(Cached(boxes, "organize"));
  auto stats = *cache->Stats();
  EXPECT_EQ(stats["explore"].entries, 1);
  EXPECT_EQ(stats["organize"].entries, 2);
  EXPECT_EQ(stats["explore"].hits, 3);
}

}  // namespace
}  // namespace gaga
