#include <cmath>
#include <limits>

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace gaga
