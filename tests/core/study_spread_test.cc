// The spread of a ROM-uncertainty study: percentiles (definition 7 of Hyndman
// and Fan, checked against published values and an independent computation),
// the gait-found fraction over all members, and the spread CSV and SVG.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "absl/strings/str_split.h"
#include "core/study_stats.h"
#include "tests/core/text_count.h"

namespace gaga {
namespace {

// Independent: the piecewise-linear curve through (k / (n - 1), x_(k)),
// evaluated by walking its segments (an insertion sort, no library sort).
double ReferenceQuantile(std::vector<double> x, double p) {
  for (size_t i = 1; i < x.size(); ++i)
    for (size_t j = i; j > 0 && x[j - 1] > x[j]; --j) std::swap(x[j - 1], x[j]);
  if (x.size() == 1) return x[0];
  const double step = 1.0 / static_cast<double>(x.size() - 1);
  for (size_t k = 0; k + 1 < x.size(); ++k) {
    const double p0 = static_cast<double>(k) * step, p1 = static_cast<double>(k + 1) * step;
    if (p <= p1 + 1e-15) return x[k] + (p - p0) / (p1 - p0) * (x[k + 1] - x[k]);
  }
  return x.back();
}

TEST(StudySpreadTest, PercentilesMatchPublishedValues) {
  // R: quantile(1:10, c(0.05, 0.95)) = 1.45, 9.55 (type 7, the default).
  std::vector<double> ten;
  for (int i = 10; i >= 1; --i) ten.push_back(i);  // any order
  EXPECT_NEAR(Percentile(ten, 0.05), 1.45, 1e-12);
  EXPECT_NEAR(Percentile(ten, 0.95), 9.55, 1e-12);
  // The worked example of the "C = 1" variant: the 40th percentile of
  // (15, 20, 35, 40, 50) is 29.
  const std::vector<double> five = {15, 20, 35, 40, 50};
  EXPECT_NEAR(Percentile(five, 0.4), 29, 1e-12);
  EXPECT_EQ(Percentile(five, 0), 15);
  EXPECT_EQ(Percentile(five, 1), 50);
  const std::vector<double> one = {4.25};
  EXPECT_EQ(Percentile(one, 0.05), 4.25);
  EXPECT_EQ(Percentile(one, 0.95), 4.25);
}

TEST(StudySpreadTest, PercentilesAgreeWithAnIndependentComputation) {
  std::mt19937_64 rng(12345);
  std::normal_distribution<double> normal(3.0, 2.0);
  for (int n : {2, 3, 7, 20, 21, 100, 257}) {
    std::vector<double> v(n);
    for (double& x : v) x = normal(rng);
    for (double p : {0.0, 0.05, 0.25, 0.5, 0.9, 0.95, 1.0}) {
      EXPECT_NEAR(Percentile(v, p), ReferenceQuantile(v, p), 1e-12) << "n " << n << " p " << p;
    }
    const MeanSd s = ComputeMeanSd(v);
    EXPECT_NEAR(s.p05, ReferenceQuantile(v, 0.05), 1e-12);
    EXPECT_NEAR(s.p95, ReferenceQuantile(v, 0.95), 1e-12);
    EXPECT_LE(s.min, s.p05);
    EXPECT_LE(s.p05, s.p95);
    EXPECT_LE(s.p95, s.max);
  }
}

StudyTable SpreadTable() {
  std::vector<StudyPointSamples> points(2);
  points[0].labels = {"dog"};
  points[0].repeats = {{{"fitness", 1.0}}, {{"fitness", 2.0}}, {{"fitness", 3.0}}};
  points[0].failed = 1;
  points[1].labels = {"apatosaurus"};
  points[1].failed = 2;
  return BuildStudyTable("rom", {"model"}, points, {"fitness"}, {}, /*spread=*/true);
}

TEST(StudySpreadTest, GaitFoundCountsFailedMembers) {
  const StudyTable t = SpreadTable();
  ASSERT_EQ(t.metrics, (std::vector<std::string>{kGaitFoundMetric, "fitness"}));
  const MeanSd& found = t.rows[0].stats[0];
  EXPECT_EQ(found.n, 4);                // 3 found + 1 failed
  EXPECT_DOUBLE_EQ(found.mean, 0.75);
  EXPECT_DOUBLE_EQ(found.sd, std::sqrt(0.75 * 0.25 * 4 / 3));  // Bernoulli sample SD
  EXPECT_EQ(t.rows[1].stats[0].n, 2);
  EXPECT_EQ(t.rows[1].stats[0].mean, 0.0);  // every member failed: 0, not missing
  EXPECT_EQ(t.rows[1].stats[1].n, 0);
  EXPECT_DOUBLE_EQ(t.rows[0].stats[1].p95, 2.9);
}

TEST(StudySpreadTest, SpreadCsvHasFailedAndPercentileColumns) {
  const std::string csv = StudyCsv(SpreadTable());
  const std::vector<std::string> lines = absl::StrSplit(csv, '\n');
  ASSERT_GE(lines.size(), 3u);
  EXPECT_EQ(lines[0], "model,n,failed,gait_found_mean,gait_found_sd,gait_found_p05,gait_found_p95,"
                      "fitness_mean,fitness_sd,fitness_p05,fitness_p95");
  const std::vector<std::string> row = absl::StrSplit(lines[1], ',');
  ASSERT_EQ(row.size(), 11u);
  EXPECT_EQ(row[1], "3");
  EXPECT_EQ(row[2], "1");
  EXPECT_EQ(row[3], "0.75");
  EXPECT_EQ(row[9], "1.1");  // fitness p05 of {1, 2, 3}: 1 + 0.1 x 1
  EXPECT_EQ(lines[2].substr(0, 20), "apatosaurus,0,2,0,0,");
  // A plain table keeps the dashboard's header.
  StudyTable plain = SpreadTable();
  plain.spread = false;
  EXPECT_EQ(StudyCsv(plain).find("_p05"), std::string::npos);
}

TEST(StudySpreadTest, SpreadSvgDrawsTheBandForEveryPoint) {
  const std::string svg = StudySvg(SpreadTable());
  // gait_found at both points, fitness at the one point that has it.
  EXPECT_EQ(CountOccurrences(svg, "class=\"p05-p95\""), 3);
  StudyTable plain = SpreadTable();
  plain.spread = false;
  EXPECT_EQ(CountOccurrences(StudySvg(plain), "class=\"p05-p95\""), 0);
}

}  // namespace
}  // namespace gaga
