// MemoryCache (server/run/memory_cache.h): shared entries, least recently used
// eviction by bytes (entries no job holds first), entries too large for the
// budget not kept (but counted and found while a job holds them), and
// entries a job holds kept and counted.
#include "server/run/memory_cache.h"

#include <gtest/gtest.h>

#include <string>
#include <thread>
#include <vector>

namespace gaga {
namespace {

TEST(MemoryCache, SharesEntriesAndEvictsTheLeastRecentlyUsedBeyondTheBudget) {
  MemoryCache cache(100);
  auto a = std::make_shared<const std::string>("a"), b = std::make_shared<const std::string>("b");
  cache.Put<std::string>("a", a, 40);
  cache.Put<std::string>("b", b, 40);
  EXPECT_EQ(cache.Get<std::string>("a").get(), a.get());  // the same object, not a copy; "a" is now the newer
  EXPECT_EQ(cache.bytes(), 80u);
  a.reset(), b.reset();  // no job holds them now
  auto c = std::make_shared<const std::string>("c");
  cache.Put<std::string>("c", c, 40);  // 120 > 100: "b" goes
  c.reset();
  EXPECT_EQ(cache.Get<std::string>("b"), nullptr);
  EXPECT_NE(cache.Get<std::string>("a"), nullptr);
  EXPECT_NE(cache.Get<std::string>("c"), nullptr);
  EXPECT_EQ(cache.bytes(), 80u);
  // Replacing an entry counts its new size only.
  cache.Put<std::string>("a", cache.Get<std::string>("a"), 10);
  EXPECT_EQ(cache.bytes(), 50u);
  // Larger than the whole budget: not kept, and nothing else is dropped for it.
  cache.Put<std::string>("huge", std::make_shared<const std::string>("x"), 101);
  EXPECT_EQ(cache.Get<std::string>("huge"), nullptr);
  EXPECT_NE(cache.Get<std::string>("c"), nullptr);
  // An evicted entry stays alive for whoever still holds it.
  std::shared_ptr<const std::string> held = cache.Get<std::string>("c");
  auto d = std::make_shared<const std::string>("d");
  cache.Put<std::string>("d", d, 95);  // "a" goes (no one holds it); "c" and "d" are held: they stay
  EXPECT_EQ(cache.Get<std::string>("a"), nullptr);
  EXPECT_EQ(*held, "c");
  held.reset(), d.reset();
  EXPECT_EQ(cache.Get<std::string>("x"), nullptr);  // (any Get or Put applies the budget again)
  EXPECT_LE(cache.bytes(), 100u);
}

// A job still holds "a" when "b" and "c" come: the entry nobody holds ("b",
// although newer) goes first, and "a" stays kept.
TEST(MemoryCache, EntriesNoJobHoldsGoFirst) {
  MemoryCache cache(100);
  auto a = std::make_shared<const std::string>("a");
  cache.Put<std::string>("a", a, 50);
  cache.Put<std::string>("b", std::make_shared<const std::string>("b"), 40);
  auto c = std::make_shared<const std::string>("c");
  cache.Put<std::string>("c", c, 30);  // 120 > 100
  EXPECT_EQ(cache.Get<std::string>("b"), nullptr);
  EXPECT_EQ(cache.kept_bytes(), 80u);
  EXPECT_EQ(cache.Get<std::string>("a").get(), a.get());
}

// Entries jobs hold take memory whether kept or not: they stay kept (a
// sibling finds them instead of decoding a second copy) and count against
// the budget, so what nobody holds makes room; once let go they may go.
TEST(MemoryCache, EntriesAJobHoldsStayAndCount) {
  MemoryCache cache(100);
  auto a = std::make_shared<const std::string>("a"), b = std::make_shared<const std::string>("b");
  cache.Put<std::string>("a", a, 80);
  cache.Put<std::string>("b", b, 50);  // 130 > 100, but both are held
  EXPECT_EQ(cache.bytes(), 130u);
  cache.Put<std::string>("small", std::make_shared<const std::string>("s"), 10);  // no room: nobody holds it
  EXPECT_EQ(cache.Get<std::string>("small"), nullptr);
  EXPECT_EQ(cache.Get<std::string>("a").get(), a.get());  // still there
  a.reset(), b.reset();
  EXPECT_NE(cache.Get<std::string>("b"), nullptr);  // applies the budget: "a" (older, let go) goes
  EXPECT_EQ(cache.Get<std::string>("a"), nullptr);
  EXPECT_LE(cache.bytes(), 100u);
  // Larger than the budget: not kept, but found while a job holds it.
  auto huge = std::make_shared<const std::string>("h");
  cache.Put<std::string>("huge", huge, 500);
  EXPECT_EQ(cache.Get<std::string>("huge").get(), huge.get());
  huge.reset();
  EXPECT_EQ(cache.Get<std::string>("huge"), nullptr);
}

TEST(MemoryCache, ConcurrentUseKeepsTheByteCountWithinTheBudget) {
  MemoryCache cache(1000);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&cache, t] {
      for (int i = 0; i < 2000; ++i) {
        const std::string key = std::to_string((t * 7 + i) % 50);
        if (i % 3 == 0) {
          cache.Put<std::string>(key, std::make_shared<const std::string>(key), 10 + i % 90);
        } else if (auto v = cache.Get<std::string>(key)) {
          EXPECT_EQ(*v, key);
        }
      }
    });
  }
  for (auto& th : threads) th.join();
  cache.Put<std::string>("last", std::make_shared<const std::string>("last"), 1);  // nothing held now
  EXPECT_LE(cache.bytes(), 1000u);
}

}  // namespace
}  // namespace gaga
