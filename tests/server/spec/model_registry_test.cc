// The model registry (server/spec/model_registry.h) over a real SQLite file: the
// one resolution used by job validation and job running, uploads in both
// formats, and persistence.
#include "server/spec/model_registry.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "google/protobuf/util/json_util.h"
#include "server/spec/job_spec.h"
#include "storage/stage_cache.h"
#include "tests/server/source_file.h"

namespace gaga {
namespace {

using testing::ReadSource;

class ModelRegistryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    db_ = std::filesystem::temp_directory_path() / ("gaga_model_registry_" + std::to_string(::getpid()) + "_" +
                                                    ::testing::UnitTest::GetInstance()->current_test_info()->name() +
                                                    ".db");
    Clean();
    store_ = *ModelStore::Open(db_.string());
  }
  void TearDown() override {
    store_.reset();
    Clean();
  }
  void Clean() {
    for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(db_.string() + suffix);
  }
  std::filesystem::path db_;
  std::unique_ptr<ModelStore> store_;
};

v1::UploadModelRequest Upload(const std::string& content, const std::string& name = "",
                              const std::string& format = "") {
  v1::UploadModelRequest r;
  r.set_content(content);
  r.set_name(name);
  r.set_format(format);
  return r;
}

TEST_F(ModelRegistryTest, ResolvesBuiltinsThenUploadsByNameOrHash) {
  const ModelRegistry registry(store_.get());
  const std::string dog_file = ReadSource("models/dog.textproto");
  EXPECT_EQ(registry.Resolve("dog")->name, "dog");
  EXPECT_EQ(registry.Resolve(Sha256Hex(dog_file))->name, "dog");  // a built-in by its file's hash
  EXPECT_EQ(registry.Resolve("pup").status().code(), absl::StatusCode::kNotFound);

  std::string pup = dog_file;
  pup.replace(pup.find("name: \"dog\""), 11, "name: \"pup\"");
  absl::StatusOr<v1::ModelSummary> s = registry.Upload(Upload(pup));
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->name(), "pup");  // from the file's name field
  EXPECT_TRUE(s->quadruped());
  EXPECT_EQ(registry.Resolve("pup")->name, "pup");
  EXPECT_EQ(registry.Resolve(s->sha256())->name, "pup");
  EXPECT_EQ(registry.Resolve(std::string(64, 'f')).status().code(), absl::StatusCode::kNotFound);

  // The same resolution behind job specs: with the registry the upload
  // resolves, with the built-ins only it does not.
  v1::JobSpec spec;
  spec.set_model("pup");
  spec.set_limb("fore");
  absl::StatusOr<ResolvedJob> job = ResolveJobSpec(spec, false, &registry);
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->model.name, "pup");
  EXPECT_EQ(job->limb, LimbKind::kFore);
  EXPECT_EQ(ResolveJobSpec(spec, false).status().code(), absl::StatusCode::kNotFound);

  // Survives reopening the database.
  store_ = *ModelStore::Open(db_.string());
  const ModelRegistry reopened(store_.get());
  EXPECT_EQ(reopened.Resolve("pup")->name, "pup");
}

TEST_F(ModelRegistryTest, UploadsJsonAndRefusesTakenNamesAndFiles) {
  const ModelRegistry registry(store_.get());
  absl::StatusOr<v1::ModelResource> rex = registry.Get("tyrannosaurus");
  ASSERT_TRUE(rex.ok());
  std::string json;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(rex->model(), &json).ok());
  absl::StatusOr<v1::ModelSummary> s = registry.Upload(Upload(json, "rex_json", "json"));
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->format(), "json");
  EXPECT_EQ(registry.Resolve("rex_json")->hind.FdofCount(), 7);
  // Again, same name: the stored one. Same file, other name; other file, same name: taken.
  EXPECT_EQ(registry.Upload(Upload(json, "rex_json", "json"))->sha256(), s->sha256());
  EXPECT_EQ(registry.Upload(Upload(json, "rex_two", "json")).status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(registry.Upload(Upload(json + " ", "rex_json", "json")).status().code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(registry.Upload(Upload(json, "tyrannosaurus", "json")).status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(registry.Upload(Upload(json, "../x", "json")).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(registry.Upload(Upload(json, "x", "yaml")).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(registry.Upload(Upload(std::string(5 << 20, ' '), "big")).status().code(),
            absl::StatusCode::kResourceExhausted);
  // Without a database there is nowhere to upload.
  EXPECT_EQ(ModelRegistry::BuiltinOnly().Upload(Upload(json, "x", "json")).status().code(),
            absl::StatusCode::kFailedPrecondition);
  ASSERT_EQ(registry.List()->models_size(), 6);
  EXPECT_TRUE(registry.Delete("rex_json").ok());
  EXPECT_EQ(registry.List()->models_size(), 5);
}

TEST_F(ModelRegistryTest, AnInvalidUploadReportsEveryProblemWithItsLine) {
  const ModelRegistry registry(store_.get());
  const std::string text =
      "name: \"two_bad\"\n"
      "hind {\n"
      "  root: \"pelvis\"\n"
      "  joints {\n"
      "    name: \"hip\"\n"
      "    base { r_deg: [0, 0] t_cm: [0, 0, 0] }\n"
      "    fdofs { name: \"f\" min { r_deg: [0, 0, -10] } neutral { r_deg: [0, 0, 0] } max { r_deg: [0, 0, 10] t_cm: [1] } }\n"
      "  }\n"
      "}\n";
  const absl::Status s = registry.Upload(Upload(text)).status();
  ASSERT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  const std::vector<v1::FieldViolation> v = ViolationsFromStatus(s);
  ASSERT_EQ(v.size(), 2u) << s;
  EXPECT_EQ(v[0].field(), "hind.joints[0].base.r_deg");
  EXPECT_EQ(v[0].line(), 6);
  EXPECT_EQ(v[1].field(), "hind.joints[0].fdofs[0].max.t_cm");
  EXPECT_EQ(v[1].line(), 7);
  EXPECT_GT(v[1].column(), 60);
  EXPECT_EQ(registry.Resolve("two_bad").status().code(), absl::StatusCode::kNotFound);
}

// The dog with one value replaced (the first occurrence of `from`).
std::string PoisonedDog(const std::string& from, const std::string& to, const std::string& name) {
  std::string text = ReadSource("models/dog.textproto");
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  text.replace(at, from.size(), to);
  const size_t n = text.find("name: \"dog\"");
  text.replace(n, 11, "name: \"" + name + "\"");
  return text;
}

// Poison models are refused at upload with the field and its line, and one
// stored by an older, laxer server fails the jobs that use it cleanly.
TEST_F(ModelRegistryTest, PoisonModelsAreRefusedAndAStoredOneFailsCleanly) {
  const ModelRegistry registry(store_.get());
  struct Case {
    std::string from, to, field;
  };
  const Case cases[] = {
      {"vertebra_count: 19", "vertebra_count: 2000000000", "trunk.vertebra_count"},
      {"length_cm: 80", "length_cm: 1e308", "trunk.length_cm"},
      {"default_step_length_hip_heights: ", "default_step_length_hip_heights: inf #", "hind.default_step_length_hip_heights"},
  };
  for (const Case& c : cases) {
    const absl::Status s = registry.Upload(Upload(PoisonedDog(c.from, c.to, "poison"))).status();
    ASSERT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.to;
    const std::vector<v1::FieldViolation> v = ViolationsFromStatus(s);
    ASSERT_EQ(v.size(), 1u) << s;
    EXPECT_EQ(v[0].field(), c.field) << s;
    EXPECT_GT(v[0].line(), 0) << s;
  }
  // Stored as it was before the bounds: a job on it is refused, not run.
  const std::string stored = PoisonedDog("vertebra_count: 19", "vertebra_count: 2000000000", "old_poison");
  ASSERT_TRUE(store_->Insert({Sha256Hex(stored), "old_poison", "textproto", stored, 1}).ok());
  EXPECT_EQ(registry.Resolve("old_poison").status().code(), absl::StatusCode::kFailedPrecondition);
  absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(R"({"model": "old_poison", "quad": {}})");
  ASSERT_TRUE(spec.ok());
  const absl::Status job = ResolveJobSpec(*spec, false, &registry).status();
  EXPECT_EQ(job.code(), absl::StatusCode::kInvalidArgument) << job;
  EXPECT_NE(job.message().find("trunk.vertebra_count"), std::string::npos) << job;
}

}  // namespace
}  // namespace gaga
