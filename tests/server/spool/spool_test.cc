// The Slurm spool and `gaga-server task` (server/spool/spool.h) on a real spool
// directory, with the real gaga-server binary: a task on a spool with prepared
// stage blobs reuses them, a corrupt blob is detected by its checksum and
// recomputed, an uploaded model travels as its canonical text under its
// SHA-256 (a damaged or missing file fails the task, naming it), the result is bit-identical to `gaga-server run` on the same spec
// and seed, task lists for arrays, a finished task is not run twice, SIGTERM
// leaves no outcome, and bad input is named.
#include "server/spool/spool.h"

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>

#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "server/run/job_runner.h"
#include "server/spec/job_spec.h"
#include "server/spec/model_io.h"
#include "server/spec/model_registry.h"
#include "storage/model_store.h"
#include "storage/stage_cache.h"
#include "tests/server/process_util.h"

namespace gaga {
namespace {

namespace fs = std::filesystem;
using gaga::testing::ReadText;
using gaga::testing::RunProgram;

// A small, fast Tyrannosaurus job (8 deg sampling, a short GA).
constexpr char kSpec[] = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                             "ga": {"population": 200, "iterations": 300, "seed": 3}})";

v1::JobSpec Spec(const std::string& json) { return *ParseJobSpecJson(json); }

// Clears what legitimately differs between two runs of the same spec: wall
// times, and (with `cached_too`) whether a stage came from a cache.
void StripTimings(v1::JobResult* r, bool cached_too) {
  r->mutable_explore()->clear_seconds();
  r->mutable_explore()->clear_threads();
  r->mutable_organize()->clear_seconds();
  r->mutable_gait()->clear_find_path_seconds();
  r->mutable_gait()->clear_optimum_seconds();
  r->mutable_gait()->clear_animate_seconds();
  for (auto& s : *r->mutable_stages()) {
    s.clear_seconds();
    if (cached_too) s.clear_cached();
  }
  r->clear_provenance();  // when and where it ran (server/run/provenance.h)
}

void ExpectSameResult(v1::JobResult a, v1::JobResult b, bool ignore_cached) {
  StripTimings(&a, ignore_cached);
  StripTimings(&b, ignore_cached);
  std::string diff;
  google::protobuf::util::MessageDifferencer d;
  d.ReportDifferencesToString(&diff);
  EXPECT_TRUE(d.Compare(a, b)) << diff;
  // Bit for bit: doubles are compared exactly above; the bytes agree too.
  EXPECT_EQ(a.SerializeAsString(), b.SerializeAsString());
}

std::vector<std::string> TempFiles(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().starts_with(".")) out.push_back(e.path().string());
  return out;
}

class SpoolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("gaga_spool_test_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "spool");
    spool_ = std::make_unique<Spool>(*Spool::Open((dir_ / "spool").string()));
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Runs `gaga-server task` on one task id; returns its exit code.
  int Task(const std::string& id, std::vector<std::pair<std::string, std::string>> env = {}) {
    return RunProgram({GAGA_SERVER_BIN, "task", "--spool", spool_->root().string(), "--task", id, "--threads", "2"},
                      Log(id), env);
  }
  std::string TaskErr(const std::string& id) { return ReadText(Log(id) + ".err"); }
  std::string Log(std::string id) const {
    for (char& c : id)
      if (c == '/') c = '_';
    return (dir_ / ("task_" + id + ".log")).string();
  }
  TaskOutcome Outcome(const std::string& id) {
    auto o = spool_->ReadOutcome(id);
    EXPECT_TRUE(o.ok()) << o.status();
    EXPECT_TRUE(o.ok() && o->has_value()) << "no outcome for " << id;
    return o.ok() && o->has_value() ? **o : TaskOutcome{};
  }
  static bool Cached(const TaskOutcome& o, const std::string& stage) {
    for (const auto& [name, cached] : o.stages)
      if (name == stage) return cached;
    ADD_FAILURE() << "no stage " << stage;
    return false;
  }
  JobStageKeys Keys(const std::string& json) {
    return *StageKeysForJob(*ResolveJobSpec(Spec(json), /*allow_model_paths=*/false));
  }
  // Flips one payload byte of a blob file behind the spool's back.
  void CorruptBlob(const std::string& key) {
    std::fstream f(spool_->BlobPath(key), std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(0, std::ios::end);
    const std::streamoff at = f.tellg() - std::streamoff{100};
    f.seekg(at);
    char c = 0;
    f.read(&c, 1);
    c = static_cast<char>(c ^ 0x5a);
    f.seekp(at);
    f.write(&c, 1);
  }

  fs::path dir_;
  std::unique_ptr<Spool> spool_;
};

TEST_F(SpoolTest, AColdTaskComputesAndSharesItsSpacesAndMatchesRunBitForBit) {
  ASSERT_TRUE(spool_->WriteTaskSpec("cold", Spec(kSpec)).ok());
  ASSERT_EQ(Task("cold"), 0) << TaskErr("cold");
  const TaskOutcome o = Outcome("cold");
  EXPECT_TRUE(o.succeeded);
  EXPECT_EQ(o.task_id, "cold");
  EXPECT_FALSE(Cached(o, "explore"));
  EXPECT_FALSE(Cached(o, "organize"));
  // The spaces it computed are in the spool under the keys RunJob uses.
  const JobStageKeys keys = Keys(kSpec);
  ASSERT_EQ(o.new_blobs.size(), 2u);
  EXPECT_EQ(o.new_blobs[0].stage, "explore");
  EXPECT_EQ(o.new_blobs[0].key, keys.explore);
  EXPECT_EQ(o.new_blobs[1].stage, "organize");
  EXPECT_EQ(o.new_blobs[1].key, keys.organize);
  EXPECT_EQ(o.new_blobs[1].parent, keys.explore);
  SpoolBlobInfo info;
  auto blob = spool_->ReadBlob("organize", keys.organize, &info);
  ASSERT_TRUE(blob.ok() && blob->has_value());
  EXPECT_EQ(info.sha256, Sha256Hex(**blob));
  EXPECT_EQ(info.bytes, static_cast<int64_t>((*blob)->size()));
  EXPECT_EQ(info.sha256, o.new_blobs[1].sha256);
  EXPECT_TRUE(TempFiles(spool_->root()).empty()) << TempFiles(spool_->root()).front();

  // `gaga-server run` on the same spec and seed: the same result and exports.
  const fs::path spec_file = dir_ / "spec.json", out = dir_ / "run";
  std::ofstream(spec_file) << kSpec;
  ASSERT_EQ(RunProgram({GAGA_SERVER_BIN, "run", spec_file.string(), "--out", out.string(), "--threads", "2"},
                       (dir_ / "run.log").string()),
            0);
  v1::JobResult run_result;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(ReadText((out / "result.json").string()), &run_result).ok());
  absl::StatusOr<v1::JobResult> task_result = spool_->ReadResult("cold");
  ASSERT_TRUE(task_result.ok()) << task_result.status();
  ASSERT_TRUE(task_result->has_gait());
  ExpectSameResult(run_result, *task_result, /*ignore_cached=*/false);
  ASSERT_EQ(o.exports.size(), static_cast<size_t>(run_result.exports_size()));
  ASSERT_GE(o.exports.size(), 6u);
  for (const std::string& name : o.exports) {
    absl::StatusOr<std::string> exported = spool_->ReadExport("cold", name);
    ASSERT_TRUE(exported.ok()) << exported.status();
    EXPECT_EQ(*exported, ReadText((out / name).string())) << name;
  }
}

// The keys the server places blobs under and a task looks up first
// (StageKeysForJob) are those the job runner computes and reports, for every
// kind of job: a biped with its own organize parameters, an explore-only job,
// and a quadruped whose hind pair has its own (quad.hind).
TEST_F(SpoolTest, StageKeysForJobAreTheJobRunnersKeys) {
  const std::string small = R"("explore": {"angular_resolution_deg": 15},
      "ga": {"population": 60, "iterations": 30, "seed": 2}, "animate": {"frames_per_cycle": 40})";
  for (const std::string& json : std::vector<std::string>{
           R"({"model": "dog", "organize": {"box_count": 40}, )" + small + "}",
           R"({"model": "dog", "explore_only": true, "explore": {"angular_resolution_deg": 15}})",
           R"({"model": "dog", "quad": {"hind": {"box_count": 40}}, )" + small + "}"}) {
    SCOPED_TRACE(json);
    absl::StatusOr<ResolvedJob> job = ResolveJobSpec(Spec(json), /*allow_model_paths=*/false);
    ASSERT_TRUE(job.ok()) << job.status();
    absl::StatusOr<JobStageKeys> keys = StageKeysForJob(*job);
    ASSERT_TRUE(keys.ok()) << keys.status();
    absl::StatusOr<JobOutput> run = RunJob(*job, {2, {}, nullptr});
    ASSERT_TRUE(run.ok()) << run.status();
    EXPECT_FALSE(keys->explore.empty());
    EXPECT_EQ(keys->explore, run->result.explore().cache_key());
    EXPECT_EQ(keys->organize, run->result.organize().cache_key());
  }
}

TEST_F(SpoolTest, PreparedBlobsFromTheServerCacheAreUsedNotRecomputed) {
  // The server side: a job ran through the SQLite cache, then the spaces the
  // next job needs are placed in the spool.
  auto cache = *StageCache::Open((dir_ / "gaga.db").string());
  const ResolvedJob job = *ResolveJobSpec(Spec(kSpec), false);
  absl::StatusOr<JobOutput> local = RunJob(job, {2, {}, cache.get()});
  ASSERT_TRUE(local.ok()) << local.status();
  absl::StatusOr<int> placed = PlaceStageBlobs(*cache, job, *spool_);
  ASSERT_TRUE(placed.ok()) << placed.status();
  EXPECT_EQ(*placed, 2);
  EXPECT_EQ(*PlaceStageBlobs(*cache, job, *spool_), 0) << "placed again";

  ASSERT_TRUE(spool_->WriteTaskSpec("warm", Spec(kSpec)).ok());
  ASSERT_EQ(Task("warm"), 0) << TaskErr("warm");
  const TaskOutcome o = Outcome("warm");
  EXPECT_TRUE(o.succeeded);
  EXPECT_TRUE(Cached(o, "explore"));
  EXPECT_TRUE(Cached(o, "organize"));
  EXPECT_TRUE(o.new_blobs.empty());
  EXPECT_TRUE(fs::exists(spool_->TaskDir("warm") / "progress.json"));
  // The same gait as the server's own run of the spec.
  ExpectSameResult(local->result, *spool_->ReadResult("warm"), /*ignore_cached=*/true);
}

TEST_F(SpoolTest, ACorruptBlobIsDetectedByItsChecksumAndRecomputed) {
  ASSERT_TRUE(spool_->WriteTaskSpec("first", Spec(kSpec)).ok());
  ASSERT_EQ(Task("first"), 0) << TaskErr("first");
  const JobStageKeys keys = Keys(kSpec);
  CorruptBlob(keys.organize);
  auto corrupt = spool_->ReadBlob("organize", keys.organize);
  ASSERT_TRUE(corrupt.ok());
  EXPECT_FALSE(corrupt->has_value()) << "a flipped byte went unnoticed";

  ASSERT_TRUE(spool_->WriteTaskSpec("second", Spec(kSpec)).ok());
  ASSERT_EQ(Task("second"), 0) << TaskErr("second");
  const TaskOutcome o = Outcome("second");
  EXPECT_TRUE(Cached(o, "explore"));
  EXPECT_FALSE(Cached(o, "organize"));
  EXPECT_NE(TaskErr("second").find("SHA-256"), std::string::npos) << TaskErr("second");
  ASSERT_EQ(o.new_blobs.size(), 1u);
  EXPECT_EQ(o.new_blobs[0].key, keys.organize);
  // The replacement is whole again, and the gait is unchanged.
  auto repaired = spool_->ReadBlob("organize", keys.organize);
  ASSERT_TRUE(repaired.ok());
  EXPECT_TRUE(repaired->has_value());
  ExpectSameResult(*spool_->ReadResult("first"), *spool_->ReadResult("second"), /*ignore_cached=*/true);
}

TEST_F(SpoolTest, BlobHeadersAreCheckedAgainstNameStageAndLength) {
  const std::string a(64, 'a'), b(64, 'b');
  ASSERT_TRUE(spool_->WriteBlob("explore", a, "", "payload-a").ok());
  EXPECT_EQ(**spool_->ReadBlob("explore", a), "payload-a");
  EXPECT_FALSE((*spool_->ReadBlob("organize", a)).has_value()) << "wrong stage accepted";
  fs::copy_file(spool_->BlobPath(a), spool_->BlobPath(b));
  EXPECT_FALSE((*spool_->ReadBlob("explore", b)).has_value()) << "a blob under another key's name accepted";
  std::ofstream(spool_->BlobPath(a), std::ios::app) << "x";
  EXPECT_FALSE((*spool_->ReadBlob("explore", a)).has_value()) << "a longer payload accepted";
  std::ofstream(spool_->BlobPath(a)) << "junk";
  EXPECT_FALSE((*spool_->ReadBlob("explore", a)).has_value());
  EXPECT_FALSE((*spool_->ReadBlob("explore", std::string(64, 'c'))).has_value());
  EXPECT_EQ(spool_->ReadBlob("explore", "../../etc/passwd").status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(SpoolTest, BlobsATaskComputedAreIngestedIntoTheServerCache) {
  // A job that fails in Organize Space still shares its explored space.
  const std::string failing = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                  "organize": {"step_length_hip_heights": 6}})";
  ASSERT_TRUE(spool_->WriteTaskSpec("fails", Spec(failing)).ok());
  EXPECT_EQ(Task("fails"), 1) << TaskErr("fails");
  const TaskOutcome failed = Outcome("fails");
  EXPECT_FALSE(failed.succeeded);
  EXPECT_NE(failed.code, absl::StatusCode::kOk);
  EXPECT_NE(failed.message.find("organize"), std::string::npos) << failed.message;
  ASSERT_EQ(failed.new_blobs.size(), 1u);

  ASSERT_TRUE(spool_->WriteTaskSpec("ok", Spec(kSpec)).ok());
  ASSERT_EQ(Task("ok"), 0) << TaskErr("ok");
  const TaskOutcome o = Outcome("ok");
  EXPECT_TRUE(Cached(o, "explore")) << "the failed task's explored space was not reused";
  ASSERT_EQ(o.new_blobs.size(), 1u);  // organize only

  {
    // A cache that refuses every blob (over its size limit) ingests nothing
    // and stays empty; the ingest itself does not fail.
    CacheOptions tiny;
    tiny.max_blob_bytes = 10;
    auto refusing = *StageCache::Open((dir_ / "refusing.db").string(), tiny);
    absl::StatusOr<int> none = IngestTaskBlobs(*spool_, o, *refusing);
    ASSERT_TRUE(none.ok()) << none.status();
    EXPECT_EQ(*none, 0);
    EXPECT_EQ((*refusing->Stats())["organize"].entries, 0);
  }
  auto cache = *StageCache::Open((dir_ / "gaga.db").string());
  EXPECT_EQ(*IngestTaskBlobs(*spool_, failed, *cache), 1);
  EXPECT_EQ(*IngestTaskBlobs(*spool_, o, *cache), 1);
  auto stats = *cache->Stats();
  EXPECT_EQ(stats["explore"].entries, 1);
  EXPECT_EQ(stats["organize"].entries, 1);
  // The next local job is served from the ingested spaces.
  absl::StatusOr<JobOutput> local = RunJob(*ResolveJobSpec(Spec(kSpec), false), {2, {}, cache.get()});
  ASSERT_TRUE(local.ok()) << local.status();
  for (const auto& s : local->result.stages()) {
    if (s.stage() == "explore" || s.stage() == "organize") {
      EXPECT_TRUE(s.cached()) << s.stage();
    }
  }
  ExpectSameResult(local->result, *spool_->ReadResult("ok"), /*ignore_cached=*/true);
}

TEST_F(SpoolTest, ArrayTasksComeFromTheListAndAFinishedTaskIsNotRunTwice) {
  ASSERT_TRUE(spool_->WriteTaskSpec("a0", Spec(kSpec)).ok());
  ASSERT_TRUE(spool_->WriteTaskSpec("a1", Spec(kSpec)).ok());
  absl::StatusOr<fs::path> list = spool_->WriteTaskList("study", {"a0", "a1"});
  ASSERT_TRUE(list.ok()) << list.status();
  EXPECT_EQ(*TaskIdFromList(list->string(), 1), "a1");
  EXPECT_EQ(TaskIdFromList(list->string(), 2).status().code(), absl::StatusCode::kOutOfRange);
  const std::string log = (dir_ / "array.log").string();
  const std::vector<std::string> argv = {GAGA_SERVER_BIN, "task", "--spool", spool_->root().string(),
                                         "--task-list", list->string()};
  ASSERT_EQ(RunProgram(argv, log, {{"SLURM_ARRAY_TASK_ID", "1"}}), 0) << ReadText(log + ".err");
  EXPECT_TRUE(fs::exists(spool_->TaskDir("a1") / "outcome.json"));
  EXPECT_FALSE(fs::exists(spool_->TaskDir("a0") / "outcome.json"));
  // Run again (a requeue after the outcome was written): nothing is rewritten.
  const auto written = fs::last_write_time(spool_->TaskDir("a1") / "result.pb");
  const std::string outcome = ReadText((spool_->TaskDir("a1") / "outcome.json").string());
  ASSERT_EQ(RunProgram(argv, log, {{"SLURM_ARRAY_TASK_ID", "1"}}), 0) << ReadText(log + ".err");
  EXPECT_EQ(fs::last_write_time(spool_->TaskDir("a1") / "result.pb"), written);
  EXPECT_EQ(ReadText((spool_->TaskDir("a1") / "outcome.json").string()), outcome);
  EXPECT_EQ(RunProgram(argv, log, {{"SLURM_ARRAY_TASK_ID", "2"}}), 2);
  EXPECT_NE(ReadText(log + ".err").find("past the end"), std::string::npos) << ReadText(log + ".err");
  EXPECT_EQ(RunProgram({GAGA_SERVER_BIN, "task", "--spool", spool_->root().string(), "--task-list", list->string()},
                       log),
            2);
  EXPECT_NE(ReadText(log + ".err").find("SLURM_ARRAY_TASK_ID"), std::string::npos);
}

TEST_F(SpoolTest, BadInputIsNamed) {
  EXPECT_EQ(Task("../etc"), 2);
  EXPECT_NE(TaskErr("../etc").find("--task"), std::string::npos) << TaskErr("../etc");
  EXPECT_EQ(Task("absent"), 2);
  EXPECT_NE(TaskErr("absent").find("spec.json"), std::string::npos) << TaskErr("absent");
  // An invalid spec: a FAILED outcome naming the field (final, not retried).
  fs::create_directories(spool_->TaskDir("invalid"));
  std::ofstream(spool_->TaskDir("invalid") / "spec.json") << R"({"model": "dog", "ga": {"population": 1}})";
  EXPECT_EQ(Task("invalid"), 2);
  const TaskOutcome o = Outcome("invalid");
  EXPECT_FALSE(o.succeeded);
  EXPECT_EQ(o.code, absl::StatusCode::kInvalidArgument);
  EXPECT_NE(o.message.find("ga.population"), std::string::npos) << o.message;
  // A spool that is not a directory.
  std::ofstream(dir_ / "file") << "x";
  const std::string log = (dir_ / "bad_spool.log").string();
  EXPECT_EQ(RunProgram({GAGA_SERVER_BIN, "task", "--spool", (dir_ / "file").string(), "--task", "x"}, log), 2);
  EXPECT_NE(ReadText(log + ".err").find("--spool"), std::string::npos);
  // A directory nobody can write into, root included.
  const absl::Status unwritable = Spool::Open("/proc", "slurm.spool_dir").status();
  EXPECT_EQ(unwritable.code(), absl::StatusCode::kFailedPrecondition) << unwritable;
  EXPECT_NE(unwritable.message().find("slurm.spool_dir: the spool directory '/proc/tasks' is not writable"),
            std::string::npos)
      << unwritable;
  EXPECT_EQ(Spool::Open((dir_ / "missing").string(), "slurm.spool_dir").status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(Spool::Open((dir_ / "missing").string(), "slurm.spool_dir").status().message().find("slurm.spool_dir"),
            std::string::npos);
}

TEST_F(SpoolTest, AnUploadedModelTravelsByItsContentHashAndTheTaskChecksIt) {
  // The server's registry: the Tyrannosaurus file, renamed, uploaded as rex_up.
  auto models = *ModelStore::Open((dir_ / "server.db").string());
  const ModelRegistry registry(models.get());
  std::string rex(*BuiltinModelText("tyrannosaurus"));
  const std::string from = "name: \"tyrannosaurus\"";
  ASSERT_NE(rex.find(from), std::string::npos);
  rex.replace(rex.find(from), from.size(), "name: \"rex_file\"");
  v1::UploadModelRequest up;
  up.set_name("rex_up");
  up.set_content(rex);
  ASSERT_TRUE(registry.Upload(up).ok());
  auto write = [&](const std::string& id, const std::string& model) {
    const v1::JobSpec spec = Spec(R"({"model": ")" + model + R"(", "explore": {"angular_resolution_deg": 10},
                                      "explore_only": true})");
    absl::StatusOr<ResolvedJob> job = ResolveJobSpec(spec, false, &registry);
    EXPECT_TRUE(job.ok()) << job.status();
    absl::StatusOr<v1::JobSpec> written = WriteSpoolTask(*spool_, id, spec, *job, registry, nullptr);
    EXPECT_TRUE(written.ok()) << written.status();
    return written.ok() ? written->model() : "";
  };
  // By name and by hash: one file, the canonical text of the resolved model.
  const std::string ref = write("by_name", "rex_up");
  EXPECT_EQ(write("by_hash", Sha256Hex(rex)), ref);
  const fs::path file = spool_->root() / ref;
  ASSERT_TRUE(ref.starts_with("models/") && ref.ends_with(".textproto")) << ref;
  EXPECT_EQ(ref, "models/" + Sha256Hex(ReadText(file.string())) + ".textproto");
  absl::StatusOr<Model> spooled = LoadModel(file.string());
  ASSERT_TRUE(spooled.ok()) << spooled.status();
  EXPECT_EQ(spooled->name, "rex_up");
  EXPECT_EQ(ModelToProto(*spooled).SerializeAsString(), ModelToProto(*registry.Resolve("rex_up")).SerializeAsString());
  // A built-in stays a name; nothing else is spooled.
  EXPECT_EQ(write("builtin", "tyrannosaurus"), "tyrannosaurus");
  EXPECT_EQ(std::distance(fs::directory_iterator(spool_->root() / "models"), fs::directory_iterator()), 1);

  ASSERT_EQ(Task("by_hash"), 0) << TaskErr("by_hash");
  EXPECT_EQ(spool_->ReadResult("by_hash")->model(), "rex_up");
  // A damaged file fails the task on its checksum; a missing one is named.
  std::ofstream(file, std::ios::app) << "# edited\n";
  EXPECT_EQ(write("damaged", "rex_up"), ref);  // rewritten: the server repairs it
  std::ofstream(file, std::ios::app) << "# edited\n";
  EXPECT_EQ(Task("damaged"), 1) << TaskErr("damaged");
  EXPECT_EQ(Outcome("damaged").code, absl::StatusCode::kDataLoss);
  EXPECT_NE(Outcome("damaged").message.find("SHA-256"), std::string::npos) << Outcome("damaged").message;
  EXPECT_EQ(write("repaired", "rex_up"), ref);
  ASSERT_EQ(Task("repaired"), 0) << TaskErr("repaired");
  fs::remove(file);
  EXPECT_EQ(Task("by_name"), 1) << TaskErr("by_name");
  EXPECT_EQ(Outcome("by_name").code, absl::StatusCode::kNotFound);
  EXPECT_NE(Outcome("by_name").message.find(file.string()), std::string::npos) << Outcome("by_name").message;
}

TEST_F(SpoolTest, SigtermStopsATaskWithoutAnOutcome) {
  // Long enough to be caught in its GA (scancel sends SIGTERM first).
  const std::string slow = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                               "ga": {"population": 1000, "iterations": 1000000}})";
  ASSERT_TRUE(spool_->WriteTaskSpec("slow", Spec(slow)).ok());
  const std::string log = (dir_ / "slow.log").string();
  const pid_t pid = gaga::testing::Spawn(
      {GAGA_SERVER_BIN, "task", "--spool", spool_->root().string(), "--task", "slow", "--threads", "2"}, log);
  const fs::path progress = spool_->TaskDir("slow") / "progress.json";
  for (int i = 0; i < 400 && ReadText(progress.string()).find("find_path") == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  EXPECT_NE(ReadText(progress.string()).find("find_path"), std::string::npos) << "never reached its GA";
  const auto t0 = std::chrono::steady_clock::now();
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0);
  EXPECT_EQ(gaga::testing::ExitCode(status), 143) << ReadText(log + ".err");
  EXPECT_FALSE(fs::exists(spool_->TaskDir("slow") / "outcome.json"));
  EXPECT_FALSE(fs::exists(spool_->TaskDir("slow") / "result.pb"));
}

}  // namespace
}  // namespace gaga
