// Study tables: M and SD, the table's column order, CSV and SVG.
#include "core/study_stats.h"

#include <cmath>
#include <regex>

#include <gtest/gtest.h>

#include "tests/core/text_count.h"

namespace gaga {
namespace {

TEST(StudyStatsTest, MeanAndSampleStandardDeviation) {
  const std::vector<double> v = {2, 4, 4, 4, 5, 5, 7, 9};
  const MeanSd s = ComputeMeanSd(v);
  EXPECT_EQ(s.n, 8);
  EXPECT_DOUBLE_EQ(s.mean, 5.0);
  EXPECT_DOUBLE_EQ(s.sd, std::sqrt(32.0 / 7.0));  // n - 1 in the denominator
  EXPECT_EQ(s.min, 2);
  EXPECT_EQ(s.max, 9);
  const std::vector<double> one = {3.5};
  EXPECT_EQ(ComputeMeanSd(one).sd, 0.0);
  EXPECT_EQ(ComputeMeanSd(one).mean, 3.5);
  const std::vector<double> constant(10, 0.1);
  EXPECT_EQ(ComputeMeanSd(constant).sd, 0.0);
  EXPECT_EQ(ComputeMeanSd({}).n, 0);
}

StudyTable Table() {
  std::vector<StudyPointSamples> points(3);
  points[0].labels = {"0"};
  points[0].x = {0.0};
  points[0].repeats = {{{"fitness", 1.0}, {"observables.yaw_deg", 10}}, {{"fitness", 3.0}, {"observables.yaw_deg", 14}}};
  points[1].labels = {"0.5"};
  points[1].x = {0.5};
  points[1].repeats = {{{"fitness", 2.0}, {"zeta", 1}}};
  points[1].failed = 1;
  points[2].labels = {"0.9"};
  points[2].x = {0.9};
  return BuildStudyTable("t", {"ga.tournament_probability"}, points, {"fitness", "observables.yaw_deg"},
                         {{"observables.yaw_deg", "deg"}});
}

TEST(StudyStatsTest, TheTableHasOneRowPerPointAndTheGivenMetricOrder) {
  const StudyTable t = Table();
  EXPECT_EQ(t.metrics, (std::vector<std::string>{"fitness", "observables.yaw_deg", "zeta"}));
  EXPECT_EQ(t.units, (std::vector<std::string>{"", "deg", ""}));
  ASSERT_EQ(t.rows.size(), 3u);
  EXPECT_EQ(t.rows[0].n, 2);
  EXPECT_DOUBLE_EQ(t.rows[0].stats[0].mean, 2.0);
  EXPECT_DOUBLE_EQ(t.rows[0].stats[0].sd, std::sqrt(2.0));
  EXPECT_DOUBLE_EQ(t.rows[0].stats[1].mean, 12.0);
  EXPECT_EQ(t.rows[0].stats[2].n, 0);  // zeta only at 0.5
  EXPECT_EQ(t.rows[1].failed, 1);
  EXPECT_EQ(t.rows[2].n, 0);
}

TEST(StudyStatsTest, CsvHasAHeaderAndOneRowPerPoint) {
  const std::string csv = StudyCsv(Table());
  std::vector<std::string> lines;
  for (size_t a = 0, b; a < csv.size(); a = b + 1) {
    b = csv.find('\n', a);
    lines.push_back(csv.substr(a, b - a));
  }
  ASSERT_EQ(lines.size(), 4u) << csv;
  EXPECT_EQ(lines[0], "ga.tournament_probability,n,fitness_mean,fitness_sd,observables.yaw_deg_mean,observables.yaw_deg_sd,"
                      "zeta_mean,zeta_sd");
  EXPECT_EQ(lines[1], "0,2,2,1.414213562,12,2.828427125,,");
  EXPECT_EQ(lines[2], "0.5,1,2,0,,,1,0");
  EXPECT_EQ(lines[3], "0.9,0,,,,,,");
}

TEST(StudyStatsTest, CsvQuotesCellsWithCommas) {
  std::vector<StudyPointSamples> points(1);
  points[0].labels = {"[\"a\",\"b\"]"};
  points[0].x = {std::nullopt};
  points[0].repeats = {{{"fitness", 1.0}}};
  const std::string csv = StudyCsv(BuildStudyTable("t", {"remove_fdofs"}, points, {}, {}));
  EXPECT_NE(csv.find("\"[\"\"a\"\",\"\"b\"\"]\",1,1,0"), std::string::npos) << csv;
}

TEST(StudyStatsTest, TheSvgHasAPanelPerMetricWithAnErrorBarPerPoint) {
  const StudyTable t = Table();
  const std::string svg = StudySvg(t);
  EXPECT_EQ(svg.rfind("<svg", 0), 0u);
  EXPECT_EQ(CountOccurrences(svg, "class=\"panel\""), 3);
  // fitness: 2 points with values, yaw: 1, zeta: 1.
  EXPECT_EQ(CountOccurrences(svg, "class=\"errbar\""), 4);
  EXPECT_EQ(CountOccurrences(svg, "class=\"mean\""), 4);
  EXPECT_NE(svg.find("observables.yaw_deg (deg)"), std::string::npos);
  // The SD bar of fitness at 0 spans 2 +- 1.414: its pixel length is positive.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(svg, m, std::regex("class=\"errbar\" x1=\"[0-9.]+\" x2=\"[0-9.]+\" y1=\"([0-9.]+)\" y2=\"([0-9.]+)\"")));
  EXPECT_GT(std::stod(m[1]) - std::stod(m[2]), 10.0);
  const std::string only = StudySvg(t, {"fitness"});
  EXPECT_EQ(CountOccurrences(only, "class=\"panel\""), 1);
}

TEST(StudyStatsTest, SeriesPerCombinationOfTheOtherAxes) {
  std::vector<StudyPointSamples> points;
  for (const char* model : {"dog", "apatosaurus"}) {
    for (double x : {0.0, 0.5}) {
      StudyPointSamples p;
      p.labels = {x == 0 ? "0" : "0.5", model};
      p.x = {x, std::nullopt};
      p.repeats = {{{"fitness", x + 1}}, {{"fitness", x + 2}}};
      points.push_back(p);
    }
  }
  const std::string svg = StudySvg(BuildStudyTable("t", {"quad.ipsilateral_phase", "model"}, points, {}, {}));
  EXPECT_NE(svg.find("model=dog"), std::string::npos);
  EXPECT_NE(svg.find("model=apatosaurus"), std::string::npos);
  EXPECT_EQ(CountOccurrences(svg, "<polyline"), 2);  // one line per model
}

}  // namespace
}  // namespace gaga
