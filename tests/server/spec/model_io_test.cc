// Model file diagnostics: each broken model names file, line, field and reason.
#include "server/spec/model_io.h"

#include <ostream>
#include <string>

#include <gtest/gtest.h>

#include "tests/server/source_file.h"

namespace gaga {
namespace {

// A valid two-joint model, written inline. Line numbers below refer to it.
constexpr char kGood[] = R"pb(name: "toy"
hind {
  root: "sacrum"
  joints {
    name: "hip"
    base { r_deg: [0, 0, 0] t_cm: [-8, -9, -8] }
    fdofs {
      name: "hip_flex"
      min { r_deg: [-20, 0, 0] t_cm: [0, 0, 0] }
      neutral { r_deg: [0, 0, 0] t_cm: [0, 0, 0] }
      max { r_deg: [20, 0, 0] t_cm: [0, 0, 0] }
    }
  }
  joints {
    name: "knee"
    base { r_deg: [0, 0, 0] t_cm: [0, 0, 41] }
    fdofs {
      name: "knee_flex"
      min { r_deg: [-30, 0, 0] t_cm: [0, 0, 0] }
      neutral { r_deg: [0, 0, 0] t_cm: [0, 0, 0] }
      max { r_deg: [30, 0, 0] t_cm: [0, 0, 0] }
    }
  }
  world_from_root_r_deg: [90, 0, 0]
  default_step_length_hip_heights: 0.5
}
)pb";

using testing::ReplaceFirst;

ModelDiagnostic Only(const ParsedModel& p) {
  EXPECT_EQ(p.errors.size(), 1u);
  for (const auto& e : p.errors) std::printf("  diagnostic: %s\n", e.ToString().c_str());

  return p.errors.empty() ? ModelDiagnostic{} : p.errors.front();
}

TEST(ModelIo, GoodModelParsesInTextAndJson) {
  const ParsedModel p = ParseModel(kGood, "toy.textproto", ModelFormat::kTextProto);
  ASSERT_TRUE(p.errors.empty()) << p.errors[0].ToString();
  ASSERT_TRUE(p.model.has_value());
  EXPECT_EQ(p.model->hind.joints.size(), 2u);
  EXPECT_EQ(p.model->hind.joints[1].base.t_cm[2], 41);
  // The same model through the JSON mapping of the schema.
  const std::string json = R"({"name": "toy", "hind": {"root": "s", "default_step_length_hip_heights": 0.5,
    "world_from_root_r_deg": [90, 0, 0],
    "joints": [{"name": "hip", "fdofs": [{"name": "hip_flex", "min": {"r_deg": [-20, 0, 0]},
      "neutral": {}, "max": {"r_deg": [20, 0, 0]}}]}]}})";
  const ParsedModel j = ParseModel(json, "toy.json", ModelFormat::kJson);
  ASSERT_TRUE(j.errors.empty()) << j.errors[0].ToString();
  EXPECT_EQ(j.model->hind.joints[0].fdofs[0].max.r_deg[0], 20);
}

// One edit of kGood (its first occurrence of `from` becomes `to`) and the one
// diagnostic it must give: file, line, field and a part of the reason.
struct BrokenModel {
  const char* name;
  const char* from;
  const char* to;
  int line;
  const char* field;
  const char* reason;
};
void PrintTo(const BrokenModel& c, std::ostream* os) { *os << c.name; }

const BrokenModel kBrokenModels[] = {
    {"UnknownFieldNamesLineAndField", "    name: \"knee\"\n", "    name: \"knee\"\n    stiffness: 3\n", 16,
     "stiffness", "unknown field"},
    {"MissingKeyframe", "      min { r_deg: [-30, 0, 0] t_cm: [0, 0, 0] }\n", "", 17,  // the fdofs block
     "hind.joints[1].fdofs[0]", "missing keyframe 'min'"},
    {"MinEqualToMaxOnEveryComponent", "max { r_deg: [30, 0, 0] t_cm: [0, 0, 0] }",
     "max { r_deg: [-30, 0, 0] t_cm: [0, 0, 0] }", 21, "hind.joints[1].fdofs[0].max", "min equals max"},
    {"NanAngle", "min { r_deg: [-20, 0, 0]", "min { r_deg: [nan, 0, 0]", 9, "hind.joints[0].fdofs[0].min.r_deg[0]",
     "finite"},
    {"OutOfRangeAngle", "base { r_deg: [0, 0, 0] t_cm: [0, 0, 41] }", "base { r_deg: [0, 200, 0] t_cm: [0, 0, 41] }",
     16, "hind.joints[1].base.r_deg[1]", "outside [-180, 180]"},
    {"DuplicateJointNames", "name: \"knee\"", "name: \"hip\"", 15, "hind.joints[1].name",
     "duplicate joint name 'hip'"},
    {"NeutralsThatDifferWithinAJoint", "      max { r_deg: [20, 0, 0] t_cm: [0, 0, 0] }\n    }\n",
     "      max { r_deg: [20, 0, 0] t_cm: [0, 0, 0] }\n    }\n    fdofs {\n      name: \"hip_abd\"\n"
     "      min { r_deg: [0, -8, 0] }\n      neutral { r_deg: [-12, 0, 0] }\n"
     "      max { r_deg: [0, 8, 0] }\n    }\n",
     16, "hind.joints[0].fdofs[1].neutral", "must coincide"},
};

class ModelIoBroken : public ::testing::TestWithParam<BrokenModel> {};

TEST_P(ModelIoBroken, OneDiagnosticNamesFileLineFieldAndReason) {
  const BrokenModel& c = GetParam();
  const std::string text = ReplaceFirst(kGood, c.from, c.to);
  const ModelDiagnostic d = Only(ParseModel(text, "toy.textproto", ModelFormat::kTextProto));
  EXPECT_EQ(d.file, "toy.textproto");
  EXPECT_EQ(d.line, c.line);
  EXPECT_EQ(d.field, c.field);
  EXPECT_NE(d.reason.find(c.reason), std::string::npos) << d.reason;
}

INSTANTIATE_TEST_SUITE_P(ModelIo, ModelIoBroken, ::testing::ValuesIn(kBrokenModels),
                         [](const ::testing::TestParamInfo<BrokenModel>& info) { return info.param.name; });

TEST(ModelIo, UnknownFieldInJson) {
  const ModelDiagnostic d = Only(ParseModel(R"({"name": "toy", "colour": "red"})", "toy.json", ModelFormat::kJson));
  EXPECT_EQ(d.field, "colour");
}

// JSON model files are strict RFC 8259 on every path (REST, gRPC, files):
// the protobuf parser alone would take the last of two "name" keys.
TEST(ModelIo, JsonThatIsNotStrictNamesLineColumnAndReason) {
  const ModelDiagnostic dup = Only(ParseModel("{\"name\": \"toy\",\n \"name\": \"other\"}", "toy.json", ModelFormat::kJson));
  EXPECT_EQ(dup.file, "toy.json");
  EXPECT_EQ(dup.line, 2);
  EXPECT_GT(dup.column, 0);
  EXPECT_NE(dup.reason.find("duplicate key 'name'"), std::string::npos) << dup.reason;
  const ModelDiagnostic comma = Only(ParseModel(R"({"name": "toy",})", "toy.json", ModelFormat::kJson));
  EXPECT_EQ(comma.line, 1);
  EXPECT_FALSE(comma.reason.empty());
}

TEST(ModelIo, EmptyLimb) {
  const std::string text = "name: \"toy\"\nhind {\n  root: \"sacrum\"\n  default_step_length_hip_heights: 0.5\n}\n";
  const ParsedModel p = ParseModel(text, "toy.textproto", ModelFormat::kTextProto);
  ASSERT_FALSE(p.errors.empty());
  EXPECT_EQ(p.errors[0].field, "hind.joints");
  EXPECT_EQ(p.errors[0].line, 2);  // falls back to the enclosing limb
  EXPECT_NE(p.errors[0].reason.find("no joints"), std::string::npos);
}

TEST(ModelIo, WrongVectorLengthAndSyntaxError) {
  const std::string text = ReplaceFirst(kGood, "t_cm: [0, 0, 41]", "t_cm: [0, 41]");
  const ModelDiagnostic d = Only(ParseModel(text, "toy.textproto", ModelFormat::kTextProto));
  EXPECT_EQ(d.field, "hind.joints[1].base.t_cm");
  EXPECT_NE(d.reason.find("exactly 3"), std::string::npos);
  const ParsedModel broken = ParseModel("name: \"toy\"\nhind {\n", "x.textproto", ModelFormat::kTextProto);
  ASSERT_FALSE(broken.errors.empty());
  EXPECT_GT(broken.errors[0].line, 0);
  EXPECT_FALSE(broken.model.has_value());
}

TEST(ModelIo, AllErrorsAreReportedTogether) {
  std::string text = ReplaceFirst(kGood, "name: \"knee\"", "name: \"hip\"");
  text = ReplaceFirst(text, "max { r_deg: [30, 0, 0] t_cm: [0, 0, 0] }", "max { r_deg: [-30, 0, 0] t_cm: [0, 0, 0] }");
  const ParsedModel p = ParseModel(text, "toy.textproto", ModelFormat::kTextProto);
  EXPECT_EQ(p.errors.size(), 2u);
  const absl::Status s = DiagnosticsToStatus(p.errors);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("toy.textproto:15:"), std::string::npos) << s.message();
}

TEST(ModelIo, UnknownBuiltinIsNotFound) {
  EXPECT_EQ(LoadModel("stegosaurus").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(LoadModel("/no/such/file.textproto").status().code(), absl::StatusCode::kNotFound);
}

TEST(ModelIo, ProtoRoundTripKeepsEveryValue) {
  const Model m = *LoadModel("apatosaurus");
  const Model back = ModelFromProto(ModelToProto(m));
  ASSERT_EQ(back.fore->joints.size(), m.fore->joints.size());
  EXPECT_EQ(back.fore->joints[2].fdofs[0].min, m.fore->joints[2].fdofs[0].min);
  EXPECT_EQ(back.trunk->vertebra_count, 9);
}

}  // namespace
}  // namespace gaga
