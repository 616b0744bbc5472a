#include <cmath>
#include <functional>
#include <limits>
#include <string>

#include <gtest/gtest.h>

#include "core/explore.h"
#include "core/model.h"

namespace gaga {
namespace {

Model GoodModel() {
  Model m;
  m.name = "toy";
  m.hind.root = "sacrum";
  m.hind.default_step_length_hip_heights = 0.5;
  Joint hip{"hip", {}, {}};
  hip.fdofs.push_back({"hip_flex", {{-20, 0, 0}, {}}, {}, {{20, 0, 0}, {}}});
  hip.fdofs.push_back({"hip_abd", {{0, -8, 0}, {}}, {}, {{0, 8, 0}, {}}});
  m.hind.joints.push_back(hip);
  m.hind.joints.push_back({"knee", {{}, {0, 0, 40}}, {{"knee_flex", {{-30, 0, 0}, {}}, {}, {{30, 0, 0}, {}}}}});
  return m;
}

bool HasIssue(const std::vector<ModelIssue>& issues, const std::string& field, const std::string& word) {
  for (const ModelIssue& i : issues) {
    if (i.field == field && i.reason.find(word) != std::string::npos) return true;
  }
  return false;
}

TEST(ValidateModel, AcceptsAGoodModel) { EXPECT_TRUE(ValidateModel(GoodModel()).empty()); }

TEST(ValidateModel, EmptyLimb) {
  Model m = GoodModel();
  m.hind.joints.clear();
  EXPECT_TRUE(HasIssue(ValidateModel(m), "hind.joints", "no joints"));
}

TEST(ValidateModel, MinEqualsMaxOnEveryComponent) {
  Model m = GoodModel();
  m.hind.joints[1].fdofs[0].max = m.hind.joints[1].fdofs[0].min;
  EXPECT_TRUE(HasIssue(ValidateModel(m), "hind.joints[1].fdofs[0].max", "min equals max"));
}

TEST(ValidateModel, NanAndOutOfRangeAngles) {
  Model m = GoodModel();
  m.hind.joints[0].fdofs[1].min.r_deg[1] = std::numeric_limits<double>::quiet_NaN();
  m.hind.joints[1].base.r_deg[2] = 270;
  const auto issues = ValidateModel(m);
  EXPECT_TRUE(HasIssue(issues, "hind.joints[0].fdofs[1].min.r_deg[1]", "finite"));
  EXPECT_TRUE(HasIssue(issues, "hind.joints[1].base.r_deg[2]", "outside [-180, 180]"));
}

TEST(ValidateModel, DuplicateJointNames) {
  Model m = GoodModel();
  m.hind.joints[1].name = "hip";
  EXPECT_TRUE(HasIssue(ValidateModel(m), "hind.joints[1].name", "duplicate joint name 'hip'"));
}

TEST(ValidateModel, NeutralsThatDifferWithinAJoint) {
  Model m = GoodModel();
  m.hind.joints[0].fdofs[1].neutral.r_deg[0] = -12;
  EXPECT_TRUE(HasIssue(ValidateModel(m), "hind.joints[0].fdofs[1].neutral", "must coincide"));
}

TEST(ValidateModel, QuadrupedNeedsTrunkAndForeTogether) {
  Model m = GoodModel();
  m.fore = m.hind;
  for (Joint& j : m.fore->joints) {
    j.name += "_f";
    for (Fdof& f : j.fdofs) f.name += "_f";
  }
  EXPECT_TRUE(HasIssue(ValidateModel(m), "trunk", "needs both"));
  m.trunk = Trunk{0, 100, 2, 2, ""};
  EXPECT_TRUE(HasIssue(ValidateModel(m), "trunk.vertebra_count", ">= 1"));
}

Model GoodQuadruped() {
  Model m = GoodModel();
  m.fore = m.hind;
  for (Joint& j : m.fore->joints) {
    j.name += "_f";
    for (Fdof& f : j.fdofs) f.name += "_f";
  }
  m.trunk = Trunk{9, 270, 2, 2, ""};
  return m;
}

// Poison models: each breaks one bound and is refused with that field named.
struct Poison {
  const char* what;
  std::function<void(Model*)> apply;
  const char* field;
  const char* word;  // in the reason
};

TEST(ValidateModel, RefusesEveryValueOutsideItsBound) {
  const double inf = std::numeric_limits<double>::infinity();
  const Poison table[] = {
      {"FDOF translation -1e300 cm", [](Model* m) { m->hind.joints[0].fdofs[0].min.t_cm[0] = -1e300; },
       "hind.joints[0].fdofs[0].min.t_cm[0]", "outside [-100000, 100000]"},
      {"base translation 1e308 cm", [](Model* m) { m->hind.joints[1].base.t_cm[2] = 1e308; },
       "hind.joints[1].base.t_cm[2]", "outside"},
      {"translation inf", [inf](Model* m) { m->hind.joints[1].fdofs[0].max.t_cm[1] = inf; },
       "hind.joints[1].fdofs[0].max.t_cm[1]", "finite"},
      {"step length inf", [inf](Model* m) { m->hind.default_step_length_hip_heights = inf; },
       "hind.default_step_length_hip_heights", "(0, 10]"},
      {"step length NaN",
       [](Model* m) { m->hind.default_step_length_hip_heights = std::numeric_limits<double>::quiet_NaN(); },
       "hind.default_step_length_hip_heights", "(0, 10]"},
      {"step length 11", [](Model* m) { m->hind.default_step_length_hip_heights = 11; },
       "hind.default_step_length_hip_heights", "(0, 10]"},
      {"5000 joints",
       [](Model* m) {
         for (int i = 0; m->hind.joints.size() < 5000; ++i) {
           Joint j = m->hind.joints[1];
           j.name = "j" + std::to_string(i);
           j.fdofs[0].name = "f" + std::to_string(i);
           m->hind.joints.push_back(j);
         }
       },
       "hind.joints", "at most 32"},
      {"33 joints",
       [](Model* m) {
         for (int i = 0; m->hind.joints.size() < 33; ++i) {
           Joint j = m->hind.joints[1];
           j.name = "j" + std::to_string(i);
           j.fdofs[0].name = "f" + std::to_string(i);
           m->hind.joints.push_back(j);
         }
       },
       "hind.joints", "at most 32"},
      {"17 FDOFs in a joint",
       [](Model* m) {
         for (int i = 0; m->hind.joints[1].fdofs.size() < 17; ++i) {
           Fdof f = m->hind.joints[1].fdofs[0];
           f.name = "extra" + std::to_string(i);
           m->hind.joints[1].fdofs.push_back(f);
         }
       },
       "hind.joints[1].fdofs", "at most 16"},
      {"world_from_root 400 deg", [](Model* m) { m->hind.world_from_root_r_deg[1] = 400; },
       "hind.world_from_root_r_deg[1]", "outside [-180, 180]"},
      {"angle 1e300 deg", [](Model* m) { m->hind.joints[0].fdofs[1].max.r_deg[1] = 1e300; },
       "hind.joints[0].fdofs[1].max.r_deg[1]", "outside [-180, 180]"},
      {"joint name of 200 characters", [](Model* m) { m->hind.joints[0].name = std::string(200, 'a'); },
       "hind.joints[0].name", "at most 128"},
      {"vertebra_count 2000000000", [](Model* m) { m->trunk->vertebra_count = 2000000000; },
       "trunk.vertebra_count", "<= 1000"},
      {"vertebra_count 0", [](Model* m) { m->trunk->vertebra_count = 0; }, "trunk.vertebra_count", ">= 1"},
      {"trunk length 1e300 cm", [](Model* m) { m->trunk->length_cm = 1e300; }, "trunk.length_cm", "(0, 100000]"},
      {"trunk length NaN", [](Model* m) { m->trunk->length_cm = std::numeric_limits<double>::quiet_NaN(); },
       "trunk.length_cm", "(0, 100000]"},
      {"trunk bend 91 deg", [](Model* m) { m->trunk->dorsoventral_deg = 91; }, "trunk.dorsoventral_deg", "[0, 90]"},
      {"fore translation 2e5 cm", [](Model* m) { m->fore->joints[0].base.t_cm[0] = -2e5; },
       "fore.joints[0].base.t_cm[0]", "outside"},
  };
  ASSERT_TRUE(ValidateModel(GoodQuadruped()).empty());
  for (const Poison& p : table) {
    Model m = GoodQuadruped();
    p.apply(&m);
    const std::vector<ModelIssue> issues = ValidateModel(m);
    EXPECT_TRUE(HasIssue(issues, p.field, p.word)) << p.what << ": " << (issues.empty() ? "accepted" : issues[0].field + ": " + issues[0].reason);
    EXPECT_LE(issues.size(), 3u) << p.what;  // one issue per bad value, not one per joint
  }
}

// The validator and the explorer refuse the same limbs: one joint more than
// kMaxLimbJoints.
TEST(ValidateModel, TheJointBoundIsTheExplorers) {
  Limb limb = GoodModel().hind;
  const Joint knee = limb.joints[1];
  while (limb.joints.size() < static_cast<size_t>(kMaxLimbJoints) + 1) {
    Joint j = knee;
    j.name = "j" + std::to_string(limb.joints.size());
    j.fdofs[0].name = "f" + std::to_string(limb.joints.size());
    limb.joints.push_back(j);
  }
  Model m = GoodModel();
  m.hind = limb;
  EXPECT_TRUE(HasIssue(ValidateModel(m), "hind.joints", "at most 32"));
  absl::StatusOr<FdofGrid> grid = MakeFdofGrid(std::vector<std::vector<double>>(limb.FdofCount(), {0.0}), "test");
  ASSERT_TRUE(grid.ok()) << grid.status();
  LimbSpace space;
  const absl::Status s = ExploreLimb(limb, NeutralPlacement{}, *std::move(grid), {}, &space);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("32 joints"), std::string::npos) << s;
  limb.joints.pop_back();
  m.hind = limb;
  EXPECT_FALSE(HasIssue(ValidateModel(m), "hind.joints", "at most"));
}

}  // namespace
}  // namespace gaga
