// Cancel latency of the long-running stages: another thread raises the
// cancel flag once the stage has started (its first progress report, or its
// first instruction where a stage reports progress only at its end), and the
// stage must return CANCELLED within kBound of the raise.
#include <atomic>
#include <chrono>
#include <functional>
#include <latch>
#include <thread>

#include <gtest/gtest.h>

#include "core/explore.h"
#include "core/kinematics.h"
#include "core/organize.h"
#include "core/pipeline.h"
#include "core/trunk.h"
#include "tests/core/quad_fixture.h"

namespace gaga {
namespace {

// Every stage polls its cancel flag at least every 100 ms. Under
// AddressSanitizer (the sanitizer build) the same loops run several times
// slower, so there the bound is scaled; the Release suite checks 100 ms.
#if defined(__SANITIZE_ADDRESS__)
constexpr double kBoundSeconds = 0.5;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr double kBoundSeconds = 0.5;
#else
constexpr double kBoundSeconds = 0.1;
#endif
#else
constexpr double kBoundSeconds = 0.1;
#endif

using Clock = std::chrono::steady_clock;

// The flag and the "started" signal of one cancelled run.
class CancelProbe {
 public:
  // A control whose first progress report releases the start latch.
  StageControl Control() {
    StageControl c;
    c.cancelled = &flag_;
    c.on_progress = [this](double) { Started(); };
    return c;
  }
  void Started() {
    if (!signalled_.exchange(true)) started_.count_down();
  }
  // Runs `stage` on a thread (calling Started() first when `at_start`),
  // raises the flag once started, and returns the stage's status; *latency
  // is the time from the raise to the stage's return.
  absl::Status RunAndCancel(const std::function<absl::Status()>& stage, bool at_start, double* latency) {
    absl::Status result;
    Clock::time_point end;
    std::thread t([&] {
      if (at_start) Started();
      result = stage();
      end = Clock::now();
      Started();  // a stage that ends unstarted must not leave the test waiting
    });
    started_.wait();
    const Clock::time_point raised = Clock::now();
    flag_.store(true);
    t.join();
    *latency = std::chrono::duration<double>(end - raised).count();
    return result;
  }

 private:
  std::atomic<bool> flag_{false};
  std::atomic<bool> signalled_{false};
  std::latch started_{1};
};

// One joint with three FDOFs at 1 deg: the innermost joint's table holds all
// 1.8 million combinations, so the whole space is one block of the odometer.
Limb OneBigJointLimb() {
  Limb limb;
  limb.root = "root";
  Joint hip{"hip", {}, {}};
  hip.fdofs.push_back({"hip_flex", {{-90, 0, 0}, {}}, {}, {{90, 0, 0}, {}}});
  hip.fdofs.push_back({"hip_abd", {{0, -60, 0}, {}}, {}, {{0, 60, 0}, {}}});
  hip.fdofs.push_back({"hip_rot", {{0, 0, -40}, {}}, {}, {{0, 0, 40}, {}}});
  Joint foot{"foot", {{}, {0, 0, 60}}, {}};
  limb.joints = {hip, foot};
  limb.default_step_length_hip_heights = 0.5;
  limb.world_from_root_r_deg = *SolveStandingOrientation(limb, {-1, 0, 0});
  return limb;
}

TEST(CancelLatency, ExploreWithOneLargeJointTable) {
  const Limb limb = OneBigJointLimb();
  absl::StatusOr<NeutralPlacement> neutral = ComputeNeutralPlacement(limb);
  ASSERT_TRUE(neutral.ok()) << neutral.status();
  absl::StatusOr<FdofGrid> grid = BuildFdofGrid(limb, {1.0, 1.0});
  ASSERT_TRUE(grid.ok()) << grid.status();
  ASSERT_GT(grid->total, 1000000);
  CancelProbe probe;
  const StageControl control = probe.Control();
  LimbSpace space;
  double latency = 0;
  const absl::Status s = probe.RunAndCancel(
      [&] { return ExploreLimb(limb, *neutral, *std::move(grid), {2, control}, &space); }, /*at_start=*/true,
      &latency);
  EXPECT_EQ(s.code(), absl::StatusCode::kCancelled) << s;
  EXPECT_LT(latency, kBoundSeconds);
  std::printf("explore (one 1.8M-combination table): cancelled %.2f ms after the raise\n", latency * 1e3);
}

TEST(CancelLatency, ExploreTrunkOfAThousandVertebrae) {
  Trunk trunk = testing_quad::SyntheticTrunk();
  trunk.vertebra_count = kMaxVertebrae;
  CancelProbe probe;
  const StageControl control = probe.Control();
  TrunkSpace out;
  double latency = 0;
  const absl::Status s = probe.RunAndCancel(
      [&] { return ExploreTrunk(trunk, 60, 62, {201, 201}, &out, control); }, /*at_start=*/false, &latency);
  EXPECT_EQ(s.code(), absl::StatusCode::kCancelled) << s;
  EXPECT_LT(latency, kBoundSeconds);
  std::printf("explore trunk (1000 vertebrae, 201 x 201): cancelled %.2f ms after the raise\n", latency * 1e3);
}

TEST(CancelLatency, OrganizeOnceItReportsProgress) {
  const Limb limb = testing_quad::SyntheticHindlimb();
  LimbSpace space;
  ASSERT_TRUE(RunExploreStage(limb, {2.0, 2.0}, 2, {}, &space).ok());
  CancelProbe probe;
  const StageControl control = probe.Control();
  ConstrainedSpace cs;
  double latency = 0;
  const absl::Status s = probe.RunAndCancel(
      [&] { return RunOrganizeStage(limb, space, {}, 1, control, &cs); }, /*at_start=*/false, &latency);
  EXPECT_EQ(s.code(), absl::StatusCode::kCancelled) << s;
  EXPECT_LT(latency, kBoundSeconds);
  std::printf("organize (%lld samples): cancelled %.2f ms after the raise\n", static_cast<long long>(space.size()),
              latency * 1e3);
}

}  // namespace
}  // namespace gaga
