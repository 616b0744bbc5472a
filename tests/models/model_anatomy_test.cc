// Anatomy checks on every model file (models/*.textproto), in the world frame
// at the neutral pose (§1, §3: x lateral with the animal's right at -x, y up):
// each right limb's girdle joint (the hip, or the shoulder of a fore limb)
// lies lateral of the midline on the right, and its end effector stands
// under or outside that joint. The left limbs are the §3 mirror, so the same
// holds for them with the signs flipped; the test checks that too.
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/kinematics.h"
#include "server/spec/model_io.h"

namespace gaga {
namespace {

// "Under" the girdle joint: a foot within this lateral distance medial of it
// (the width of a foot at these scales) counts as standing under it.
constexpr double kUnderTolCm = 2.0;

std::vector<std::string> ModelFiles() {
  // The built-in models; models/reptile_pole.textproto, the appendix's
  // straight pole kept for comparison, has its hip on the midline by design.
  std::vector<std::string> out;
  for (const std::string& name : BuiltinModelNames()) out.push_back(std::string(GAGA_SOURCE_DIR) + "/models/" + name + ".textproto");
  return out;
}

// The girdle joint of a limb: the first joint named hip* or shoulder*.
int GirdleJoint(const Limb& limb) {
  for (size_t j = 0; j < limb.joints.size(); ++j) {
    const std::string& n = limb.joints[j].name;
    if (n.rfind("hip", 0) == 0 || n.rfind("shoulder", 0) == 0) return static_cast<int>(j);
  }
  return -1;
}

struct Stance {
  double girdle_x, foot_x;
};

// World x of the girdle joint and the end effector at the neutral pose,
// for the limb and for its §3 mirror image.
void NeutralStance(const Limb& limb, Stance* right, Stance* left) {
  const absl::StatusOr<NeutralPlacement> n = ComputeNeutralPlacement(limb);
  ASSERT_TRUE(n.ok()) << n.status();
  const int g = GirdleJoint(limb);
  ASSERT_GE(g, 0) << "no hip or shoulder joint";
  const std::vector<double> zero(limb.FdofCount(), 0.0);
  const std::vector<Transform> r = JointWorldPoses(limb, zero, n->X_WR0);
  *right = {r[g].p.x, r.back().p.x};
  const Limb mirrored = MirrorLimb(limb);
  const absl::StatusOr<NeutralPlacement> nl = ComputeNeutralPlacement(mirrored);
  ASSERT_TRUE(nl.ok()) << nl.status();
  const std::vector<Transform> l = JointWorldPoses(mirrored, zero, nl->X_WR0);
  *left = {l[g].p.x, l.back().p.x};
}

TEST(ModelAnatomy, GirdlesAreLateralOfTheMidlineAndFeetStandUnderOrOutsideThem) {
  const std::vector<std::string> files = ModelFiles();
  ASSERT_GE(files.size(), 5u);
  for (const std::string& file : files) {
    const absl::StatusOr<Model> m = LoadModel(file);
    ASSERT_TRUE(m.ok()) << file << ": " << m.status();
    std::vector<std::pair<const char*, const Limb*>> limbs{{"hind", &m->hind}};
    if (m->fore) limbs.push_back({"fore", &*m->fore});
    for (const auto& [kind, limb] : limbs) {
      SCOPED_TRACE(file + " " + kind);
      Stance right, left;
      NeutralStance(*limb, &right, &left);
      if (HasFatalFailure()) return;
      std::printf("%-50s %s  right girdle x %8.2f  foot x %8.2f\n", file.c_str(), kind, right.girdle_x, right.foot_x);
      // The right side is world -x.
      EXPECT_LT(right.girdle_x, 0) << "the right girdle joint is on the left of the midline";
      EXPECT_LE(right.foot_x, right.girdle_x + kUnderTolCm) << "the right foot stands medial of its girdle joint";
      EXPECT_GT(left.girdle_x, 0) << "the left girdle joint is on the right of the midline";
      EXPECT_GE(left.foot_x, left.girdle_x - kUnderTolCm) << "the left foot stands medial of its girdle joint";
    }
  }
}

}  // namespace
}  // namespace gaga
