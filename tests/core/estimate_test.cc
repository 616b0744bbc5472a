// The job estimate against the real stages: sample counts exactly as Explore
// Space counts them, the explored space's bytes as its returned containers
// hold them, the organize bound and the constrained-fraction assumption, and
// counts that saturate instead of overflowing at tiny resolutions.
#include "core/estimate.h"

#include <gtest/gtest.h>

#include "core/pipeline.h"
#include "tests/core/quad_fixture.h"

namespace gaga {
namespace {

using testing_quad::SyntheticForelimb;
using testing_quad::SyntheticHindlimb;
using testing_quad::SyntheticQuadruped;

// A limb with a translation-only FDOF, so both resolutions count.
Limb SlidingLimb() {
  Limb limb = SyntheticHindlimb();
  limb.joints[1].fdofs.push_back({"knee_slide", {{}, {0, 3, 0}}, {}, {{}, {0, -7, 0}}});
  return limb;
}

// The bytes an explored space's containers hold.
double MeasuredBytes(const LimbSpace& s) {
  double bytes = 4.0 * static_cast<double>(s.positions_cm.capacity() + s.angles_rad.capacity());
  for (const auto& v : s.grid.values) bytes += 8.0 * static_cast<double>(v.capacity());
  return bytes;
}

double MeasuredBytes(const ConstrainedSpace& c) {
  return 4.0 * static_cast<double>(c.samples.capacity() + c.siblings.capacity() + c.sibling_rms_rad.capacity() +
                                   c.back.capacity() + c.slice_items.capacity() + c.slice_start.capacity());
}

TEST(EstimateLimbSpace, CountsEveryFdofExactlyAsExploreSpace) {
  const Limb limbs[] = {SyntheticHindlimb(), SyntheticForelimb(), SlidingLimb()};
  for (const Limb& limb : limbs) {
    for (double r : {15.0, 10.0, 7.0, 5.0, 3.0, 2.0}) {
      for (SamplingRule rule : {SamplingRule::kSpec, SamplingRule::kDissertation}) {
        const SamplingParams sampling{r, r / 2, rule};
        const SpaceEstimate e = EstimateLimbSpace(limb, sampling);
        absl::StatusOr<FdofGrid> grid = BuildFdofGrid(limb, sampling);
        ASSERT_TRUE(grid.ok()) << grid.status();
        EXPECT_EQ(e.samples, grid->total) << limb.root << " at " << r;
        ASSERT_EQ(e.fdof_counts.size(), static_cast<size_t>(grid->FdofCount()));
        for (int i = 0; i < grid->FdofCount(); ++i) EXPECT_EQ(e.fdof_counts[i], grid->Count(i)) << i;
      }
    }
  }
}

// Explore at a few coarse resolutions: the count is the space's size and the
// estimated bytes are the returned containers' within 5%.
TEST(EstimateLimbSpace, BytesMatchTheExploredContainers) {
  for (const Limb& limb : {SyntheticHindlimb(), SlidingLimb()}) {
    for (double r : {15.0, 10.0, 6.0}) {
      const SamplingParams sampling{r, 2.0};
      const SpaceEstimate e = EstimateLimbSpace(limb, sampling);
      LimbSpace space;
      ASSERT_TRUE(RunExploreStage(limb, sampling, 2, {}, &space).ok());
      EXPECT_EQ(e.samples, space.size());
      const double measured = MeasuredBytes(space);
      EXPECT_GE(e.space_bytes, measured) << r;
      EXPECT_LE(e.space_bytes, 1.05 * measured) << r;
    }
  }
}

// Organize: the constrained space's containers fit the organize bound; once
// the constrained count is known, the later stages count it.
TEST(EstimateBipedJob, OrganizeBoundHoldsAndLaterStagesCountTheConstrainedSpace) {
  const Limb limb = SyntheticHindlimb();
  for (double r : {10.0, 6.0}) {
    BipedSpec spec;
    spec.sampling = {r, 5.0};
    const JobEstimate e = EstimateBipedJob(limb, spec, false, nullptr);
    ASSERT_EQ(e.stages.size(), 4u);  // explore, organize, find_path, animate
    EXPECT_EQ(e.stages[1].stage, "organize");
    LimbSpace space;
    ConstrainedSpace cs;
    ASSERT_TRUE(RunExploreStage(limb, spec.sampling, 2, {}, &space).ok());
    ASSERT_TRUE(RunOrganizeStage(limb, space, spec.organize, 2, {}, &cs).ok());
    const double measured = MeasuredBytes(space) + MeasuredBytes(cs);
    EXPECT_LE(measured, e.stages[1].bytes);
    EXPECT_LE(e.stages[1].bytes, 4 * measured);  // the bound assumes every sample constrained
    const ConstrainedCounts counts{static_cast<double>(cs.ConstrainedCount()), 0};
    const JobEstimate after = EstimateBipedJob(limb, spec, false, nullptr, &counts);
    ASSERT_EQ(after.stages[2].stage, "find_path");
    EXPECT_GE(after.stages[2].bytes, measured);  // the space and the constrained space stay live
    EXPECT_GT(after.stages[2].bytes, e.stages[2].bytes);
  }
}

TEST(EstimateQuadJob, CountsBothPairsAndNamesTheDrivingField) {
  const Model model = SyntheticQuadruped();
  QuadSpec spec;
  spec.sampling = {8.0, 5.0};
  const JobEstimate e = EstimateQuadJob(model, spec);
  ASSERT_EQ(e.spaces.size(), 2u);
  for (int k = 0; k < 2; ++k) {
    LimbSpace space;
    ASSERT_TRUE(RunExploreStage(k == 0 ? model.hind : *model.fore, spec.sampling, 2, {}, &space).ok());
    EXPECT_EQ(e.spaces[k].samples, space.size());
  }
  std::vector<std::string> stages;
  for (const StageEstimate& s : e.stages) stages.push_back(s.stage);
  EXPECT_EQ(stages, (std::vector<std::string>{"explore", "explore_fore", "organize", "organize_fore", "explore_trunk",
                                              "trunk_constraint", "find_path", "animate"}));
  // A huge population moves the peak to Find Path, named by its field.
  spec.find_path.ga.population = 1000000;
  spec.sampling = {20.0, 20.0};
  const JobEstimate big = EstimateQuadJob(model, spec);
  EXPECT_EQ(big.Peak()->stage, "find_path");
  EXPECT_EQ(big.Peak()->field, "ga.population");
  EXPECT_EQ(big.Peak()->count, 1e6);
}

TEST(EstimateBipedJob, RefineGridIsCountedWithItsField) {
  const Limb limb = SyntheticHindlimb();
  BipedSpec spec;
  spec.sampling = {10.0, 5.0};
  RefineSpec refine;
  refine.resolution_deg = 1e-6;  // 45 deg of hip flexion in 4.5e7 steps
  const JobEstimate e = EstimateBipedJob(limb, spec, false, &refine);
  const StageEstimate* peak = e.Peak();
  ASSERT_NE(peak, nullptr);
  EXPECT_EQ(peak->stage, "refine");
  EXPECT_EQ(peak->field, "refine.resolution_deg");
  EXPECT_GT(peak->count, 4.5e7);
}

// The resolutions that once overflowed: counts saturate and grow as the
// resolution shrinks, and the grid is refused instead of collapsing to one
// sample per FDOF or throwing length_error.
TEST(FdofSampleCount, SaturatesInsteadOfOverflowing) {
  const Limb limb = SyntheticHindlimb();
  const Fdof& hip = limb.joints[0].fdofs[0];  // 13 deg below neutral, 32 above
  int64_t previous = 0;
  for (double r : {1e-7, 2e-8, 1e-9, 1e-12, 1e-300, 5e-324}) {
    const SamplingParams p{r, 5.0};
    const int64_t n = FdofSampleCount(hip, p);
    EXPECT_GE(n, std::min<double>(45 / r, static_cast<double>(kSampleCountCap))) << r;
    EXPECT_GE(n, previous) << r;
    previous = n;
    EXPECT_TRUE(SampleFdof(hip, p).empty()) << r;  // too many to build: empty, no throw
    absl::StatusOr<FdofGrid> grid = BuildFdofGrid(limb, p);
    EXPECT_EQ(grid.status().code(), absl::StatusCode::kResourceExhausted) << r;
    EXPECT_NE(grid.status().message().find("explore.angular_resolution_deg"), std::string::npos);
    const SpaceEstimate e = EstimateLimbSpace(limb, p);
    EXPECT_GT(e.samples, kMaxLimbSamples) << r;
  }
  EXPECT_EQ(FdofSampleCount(hip, {5e-324, 5.0}), kSampleCountCap);
  const int64_t huge[] = {kSampleCountCap, 3};
  EXPECT_EQ(SaturatingProduct(huge), kSampleCountCap);
}

}  // namespace
}  // namespace gaga
