// Every way a job runs gives the same job. A table of specs that together set
// every field of gaga.v1.JobSpec (each §12 option, the explore, organize, GA
// and animate fields, the fore limb, explore_only, a quadrupedal job, a study
// child as the study planner makes it, a ROM-uncertainty member, an uploaded
// model by name and by SHA-256) runs through
//   (a) `gaga-server run SPEC --out DIR --db FILE` (the real binary),
//   (b) a JobManager with its LocalExecutor on a temp SQLite file (in-process,
//       the server's path), and
//   (c) `gaga-server task --spool DIR --task ID` (the real binary) on a spool
//       written by WriteSpoolTask, the code the Slurm executor submits with;
// each case's JobResult is byte-identical across the three once the
// wall-clock fields listed in kWallClockFields are cleared, and so is every
// export. A second test walks the JobSpec descriptor and fails when a field
// is set in none of the table's specs, so a new field cannot be forgotten.
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <ostream>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "server/jobs/job_manager.h"
#include "server/spec/job_spec.h"
#include "server/spec/model_io.h"
#include "server/spec/model_registry.h"
#include "server/run/provenance.h"
#include "server/spool/spool.h"
#include "server/spec/study.h"
#include "storage/job_store.h"
#include "storage/model_store.h"
#include "storage/stage_cache.h"
#include "tests/server/process_util.h"

namespace gaga {
namespace {

namespace fs = std::filesystem;
namespace pb = google::protobuf;
using gaga::testing::ReadText;
using gaga::testing::RunProgram;

// Threads inside every job, on every path (ExploreResult.threads reports it).
constexpr int kThreads = 2;

// What legitimately differs between two runs of one spec: wall-clock times.
// Everything else must be bit-identical: every path runs with kThreads and
// starts on empty stage stores, so ExploreResult.threads and StageTiming.cached
// agree too. Paths into JobResult ("stages.seconds": that field of every element).
constexpr const char* kWallClockFields[] = {
    "explore.seconds",
    "organize.seconds",
    "gait.find_path_seconds",
    "gait.optimum_seconds",
    "gait.animate_seconds",
    "stages.seconds",
    "quad.fore_explore.seconds",
    "quad.fore_organize.seconds",
    "quad.trunk.seconds",
    "quad.fore_gait.find_path_seconds",
    "quad.fore_gait.optimum_seconds",
    "quad.fore_gait.animate_seconds",
    "refine.seconds",
    "refine.steps.seconds",
};

// The uploaded model: the Tyrannosaurus with a 4% longer femur, a file that
// calls itself "rex_file", uploaded in JSON as "rex_upload".
constexpr char kUploadName[] = "rex_upload";
std::string UploadContent() {
  Model rex = *LoadModel("tyrannosaurus");
  rex.name = "rex_file";
  for (double& t : rex.hind.joints[1].base.t_cm) t *= 1.04;
  std::string json;
  pb::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  EXPECT_TRUE(pb::util::MessageToJsonString(ModelToProto(rex), &json, o).ok());
  return json;
}

struct Case {
  const char* name;
  // A job spec, or a study spec whose one child runs; "@UPLOAD_SHA256@"
  // stands for the uploaded model's hash.
  const char* spec;
};

// Coarse and short: Tyrannosaurus at 7-8 deg, the dog at 10-12 deg, 200 GA iterations.
const Case kCases[] = {
    {"explore_and_ga", R"({"model": "tyrannosaurus",
        "explore": {"angular_resolution_deg": 7, "translational_resolution_cm": 6, "sampling_rule": "dissertation"},
        "ga": {"population": 100, "iterations": 200, "crossover": 0.2, "mutation": 0.7,
               "tournament_probability": 0.8, "best_selection": true, "seed": 5, "target_height_cm": 250,
               "optimizer": "ga", "stop_after_stale_iterations": 40, "report_optimum": false,
               "weights": {"pitch": 4, "yaw": 2.5, "roll": 1.5, "vertical": 0.8, "lateral": 1.2, "fdof": 0.5}}})"},
    // The exact optimum instead of the GA (the GA's settings then unused).
    {"exact_optimizer", R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
        "ga": {"optimizer": "exact", "seed": 6}})"},
    {"organize_and_animate", R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
        "organize": {"duty_factor": 0.65, "tolerance_deg": 9, "step_length_hip_heights": 0.9,
                     "step_width_cm": 64, "box_count": 40},
        "ga": {"population": 100, "iterations": 200, "seed": 2},
        "animate": {"frames_per_cycle": 48, "step_height_hip_heights": 0.12, "cycle_seconds": 1.6}})"},
    {"scale_factor_and_factors", R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
        "organize": {"step_length_cm": 250},
        "ga": {"population": 100, "iterations": 200, "seed": 3},
        "scale": [{"joint": "knee", "factor": 1.08}, {"joint": "pes", "limb": "hind", "factors": [1.0, 0.95, 1.05]}]})"},
    {"ankle_height", R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
        "ga": {"population": 100, "iterations": 200, "seed": 4},
        "ankle_height": {"factor": 1.15, "limb": "hind", "joint": "ankle", "tolerance_cm": 0.02}})"},
    {"remove_fdofs", R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
        "organize": {"step_length_hip_heights": 0.6},
        "ga": {"population": 100, "iterations": 200, "seed": 6},
        "remove_fdofs": ["hind.hip_medial_lateral_rotation", "hip_abduction_adduction"]})"},
    {"refine", R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
        "ga": {"population": 100, "iterations": 200, "seed": 7},
        "refine": {"resolution_deg": 4, "translational_resolution_cm": 3,
                   "fdofs": ["knee_flexion_extension", "hip_flexion_extension"]}})"},
    {"fore_limb", R"({"model": "dog", "limb": "fore", "explore": {"angular_resolution_deg": 12},
        "ga": {"population": 100, "iterations": 200, "seed": 8}})"},
    {"explore_only", R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8}, "explore_only": true})"},
    {"quad", R"({"model": "dog", "explore": {"angular_resolution_deg": 10},
        "ga": {"population": 100, "iterations": 200, "seed": 9},
        "animate": {"frames_per_cycle": 40},
        "quad": {"ipsilateral_phase": 0.45, "trunk_tolerance_deg": 10, "trunk_box_cm": 3.5,
                 "trunk_mediolateral_samples": 9, "trunk_dorsoventral_samples": 7,
                 "fore_target_height_cm": 98, "pose_grid": 0.5,
                 "hind": {"duty_factor": 0.62, "tolerance_deg": 10, "step_length_hip_heights": 0.45,
                          "step_length_cm": 48, "step_width_cm": 16, "box_count": 45},
                 "fore": {"duty_factor": 0.6, "tolerance_deg": 10, "step_length_hip_heights": 0.45,
                          "step_length_cm": 47, "step_width_cm": 20, "box_count": 48}}})"},
    // The planner's child: the uploaded model by name, ankle_height.factor swept.
    {"study_child", R"({"base": {"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                 "ga": {"population": 100, "iterations": 200, "seed": 10}},
        "sweep": [{"field": "ankle_height.factor", "values": [1.1], "labels": ["k=1.1"]}],
        "repeats": 1, "models": ["rex_upload"], "best_fitness_at": [100]})"},
    // One ROM-uncertainty member as a job, and as the planner makes it from a study.
    {"rom_perturbation", R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
        "ga": {"population": 100, "iterations": 200, "seed": 12},
        "rom_perturbation": {"fraction": 0.1, "seed": 3, "member": 2}})"},
    {"rom_uncertainty_child", R"({"base": {"model": "dog", "limb": "fore", "explore": {"angular_resolution_deg": 12},
                                           "ga": {"population": 100, "iterations": 200, "seed": 13}},
        "rom_uncertainty": {"fraction": 0.1, "members": 1, "seed": 4}})"},
    {"uploaded_by_sha256", R"({"model": "@UPLOAD_SHA256@", "explore": {"angular_resolution_deg": 8},
        "ga": {"population": 100, "iterations": 200, "seed": 11},
        "scale": [{"joint": "ankle", "factor": 1.05}]})"},
};

// gtest prints a case by its name (also in ctest's test names).
void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

v1::JobSpec CaseSpec(const Case& c) {
  std::string json = c.spec;
  const std::string mark = "@UPLOAD_SHA256@";
  if (const size_t at = json.find(mark); at != std::string::npos) json.replace(at, mark.size(), Sha256Hex(UploadContent()));
  absl::StatusOr<v1::JobSpec> spec = ParseJobSpecJson(json);
  EXPECT_TRUE(spec.ok()) << c.name << ": " << spec.status();
  return spec.ok() ? *spec : v1::JobSpec();
}

std::string SpecJson(const v1::JobSpec& spec) {
  std::string json;
  pb::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  EXPECT_TRUE(pb::util::MessageToJsonString(spec, &json, o).ok());
  return json;
}

// Clears `path` (dotted field names) in `m`, in every element of a repeated
// message on the way; never creates a submessage. False for a name that is
// not a field.
bool ClearPath(pb::Message* m, const std::vector<std::string>& path, size_t at = 0) {
  const pb::FieldDescriptor* f = m->GetDescriptor()->FindFieldByName(path[at]);
  if (!f) return false;
  const pb::Reflection* r = m->GetReflection();
  if (at + 1 == path.size()) {
    r->ClearField(m, f);
    return true;
  }
  if (f->type() != pb::FieldDescriptor::TYPE_MESSAGE) return false;
  if (f->is_repeated()) {
    bool ok = true;
    for (int i = 0; i < r->FieldSize(*m, f); ++i) ok = ClearPath(r->MutableRepeatedMessage(m, f, i), path, at + 1) && ok;
    return ok;
  }
  if (!r->HasField(*m, f)) {
    // Check the rest of the path against the descriptor without creating it.
    const pb::Descriptor* d = f->message_type();
    for (size_t i = at + 1; i < path.size(); ++i) {
      const pb::FieldDescriptor* g = d ? d->FindFieldByName(path[i]) : nullptr;
      if (!g) return false;
      d = g->message_type();
    }
    return true;
  }
  return ClearPath(r->MutableMessage(m, f), path, at + 1);
}

v1::JobResult WithoutWallClock(v1::JobResult r) {
  for (const char* path : kWallClockFields) EXPECT_TRUE(ClearPath(&r, absl::StrSplit(path, '.'))) << path;
  // The provenance says how and when a result was made: its run facts (times,
  // executor, host, threads, stage reuse) differ by path; the rest must not.
  if (r.has_provenance()) *r.mutable_provenance() = ReproducibleProvenance(r.provenance());
  return r;
}

// One path's outcome: the result and the export files by name.
struct PathOutput {
  bool ok = false;
  std::string error;
  v1::JobResult result;
  std::map<std::string, std::string> exports;
};

class ExecutionPathsTest : public ::testing::TestWithParam<Case> {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / absl::StrCat("gaga_paths_", ::getpid(), "_", GetParam().name);
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  // A fresh SQLite file (no cached stages) that knows the uploaded model.
  std::string FreshDb(const std::string& name) {
    const std::string path = (dir_ / (name + ".db")).string();
    std::unique_ptr<ModelStore> store = *ModelStore::Open(path);
    v1::UploadModelRequest up;
    up.set_name(kUploadName);
    up.set_format("json");
    up.set_content(UploadContent());
    absl::StatusOr<v1::ModelSummary> s = ModelRegistry(store.get()).Upload(up);
    EXPECT_TRUE(s.ok()) << s.status();
    return path;
  }

  // (a) gaga-server run.
  PathOutput RunBinary(const v1::JobSpec& spec) {
    PathOutput out;
    const fs::path spec_file = dir_ / "run_spec.json", out_dir = dir_ / "run_out";
    std::ofstream(spec_file) << SpecJson(spec);
    const std::string log = (dir_ / "run.log").string();
    const int rc = RunProgram({GAGA_SERVER_BIN, "run", spec_file.string(), "--out", out_dir.string(), "--threads",
                               std::to_string(kThreads), "--db", FreshDb("run")},
                              log);
    if (rc != 0) {
      out.error = absl::StrCat("exit ", rc, ": ", ReadText(log + ".err"));
      return out;
    }
    pb::util::JsonParseOptions o;
    o.ignore_unknown_fields = false;
    const auto parsed = pb::util::JsonStringToMessage(ReadText((out_dir / "result.json").string()), &out.result, o);
    if (!parsed.ok()) {
      out.error = std::string(parsed.message());
      return out;
    }
    for (const std::string& name : out.result.exports()) out.exports[name] = ReadText((out_dir / name).string());
    out.ok = true;
    return out;
  }

  // (b) The job manager and its local executor, in-process.
  PathOutput RunJobManager(const v1::JobSpec& spec) {
    PathOutput out;
    const std::string db = FreshDb("jm");
    std::unique_ptr<JobStore> store = *JobStore::Open(db);
    std::unique_ptr<StageCache> cache = *StageCache::Open(db);
    std::unique_ptr<ModelStore> model_store = *ModelStore::Open(db);
    const ModelRegistry registry(model_store.get());
    JobManagerOptions options;
    options.workers = 1;
    options.threads_per_job = kThreads;
    options.models = &registry;
    std::unique_ptr<JobManager> jobs = *JobManager::Create(store.get(), cache.get(), options);
    jobs->Start();
    v1::SubmitJobRequest request;
    *request.mutable_spec() = spec;
    absl::StatusOr<v1::Job> job = jobs->Submit(request);
    if (!job.ok()) {
      out.error = job.status().ToString();
      return out;
    }
    // Until the job ends (WaitForChange wakes on every change).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
    uint64_t version = 0;
    v1::Job now = *job;
    while (now.state() == v1::PENDING || now.state() == v1::RUNNING) {
      if (std::chrono::steady_clock::now() > deadline) {
        out.error = "the job did not end within 120 s";
        return out;
      }
      absl::StatusOr<std::pair<v1::Job, uint64_t>> changed = jobs->WaitForChange(job->id(), version, 1000);
      if (!changed.ok()) {
        out.error = changed.status().ToString();
        return out;
      }
      std::tie(now, version) = *changed;
    }
    if (now.state() != v1::SUCCEEDED) {
      out.error = absl::StrCat(v1::JobState_Name(now.state()), ": ", now.error().ShortDebugString());
      return out;
    }
    absl::StatusOr<v1::JobResult> result = jobs->Result(job->id());
    if (!result.ok()) {
      out.error = result.status().ToString();
      return out;
    }
    out.result = *result;
    for (const std::string& name : out.result.exports()) {
      absl::StatusOr<v1::Export> e = jobs->GetExport(job->id(), name);
      if (!e.ok()) {
        out.error = absl::StrCat(name, ": ", e.status().ToString());
        return out;
      }
      out.exports[name] = e->data();
    }
    jobs->Shutdown();
    out.ok = true;
    return out;
  }

  // (c) gaga-server task, on a spool written as the Slurm executor writes it.
  PathOutput RunTask(const v1::JobSpec& spec) {
    PathOutput out;
    std::unique_ptr<ModelStore> model_store = *ModelStore::Open(FreshDb("server"));
    const ModelRegistry registry(model_store.get());
    fs::create_directories(dir_ / "spool");
    absl::StatusOr<Spool> spool = Spool::Open((dir_ / "spool").string());
    if (!spool.ok()) {
      out.error = spool.status().ToString();
      return out;
    }
    // Resolved as the job manager resolves it at submit.
    absl::StatusOr<ResolvedJob> job = ResolveJobSpec(spec, /*allow_model_paths=*/false, &registry);
    if (!job.ok()) {
      out.error = job.status().ToString();
      return out;
    }
    const std::string id = "t1";
    absl::StatusOr<v1::JobSpec> written = WriteSpoolTask(*spool, id, spec, *job, registry, /*cache=*/nullptr);
    if (!written.ok()) {
      out.error = written.status().ToString();
      return out;
    }
    const std::string log = (dir_ / "task.log").string();
    const int rc = RunProgram({GAGA_SERVER_BIN, "task", "--spool", spool->root().string(), "--task", id,
                               "--threads", std::to_string(kThreads)},
                              log);
    if (rc != 0) {
      out.error = absl::StrCat("exit ", rc, ": ", ReadText(log + ".err"));
      return out;
    }
    absl::StatusOr<v1::JobResult> result = spool->ReadResult(id);
    if (!result.ok()) {
      out.error = result.status().ToString();
      return out;
    }
    out.result = *result;
    for (const std::string& name : out.result.exports()) {
      absl::StatusOr<std::string> e = spool->ReadExport(id, name);
      if (!e.ok()) {
        out.error = absl::StrCat(name, ": ", e.status().ToString());
        return out;
      }
      out.exports[name] = *e;
    }
    out.ok = true;
    return out;
  }

  fs::path dir_;
};

// The spec a case runs: itself, or the study planner's one child.
v1::JobSpec JobToRun(const v1::JobSpec& spec, const ModelRegistry& registry) {
  if (!IsStudySpec(spec)) return spec;
  absl::StatusOr<StudyPlan> plan = PlanStudy(spec, &registry);
  EXPECT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan.ok() ? plan->children.size() : 0, 1u) << "a study case has one child";
  return plan.ok() && !plan->children.empty() ? plan->children[0].spec : v1::JobSpec();
}

void ExpectSame(const std::string& what, const PathOutput& a, const PathOutput& b) {
  const v1::JobResult ra = WithoutWallClock(a.result), rb = WithoutWallClock(b.result);
  std::string diff;
  pb::util::MessageDifferencer d;
  d.ReportDifferencesToString(&diff);
  EXPECT_TRUE(d.Compare(ra, rb)) << what << ":\n" << diff.substr(0, 4000);
  EXPECT_EQ(ra.SerializeAsString(), rb.SerializeAsString()) << what << ": the results differ in their bytes";
  ASSERT_EQ(a.exports.size(), b.exports.size()) << what;
  for (const auto& [name, text] : a.exports) {
    auto it = b.exports.find(name);
    ASSERT_NE(it, b.exports.end()) << what << ": no export " << name;
    EXPECT_TRUE(text == it->second) << what << ": export " << name << " differs (" << text.size() << " vs "
                                    << it->second.size() << " bytes)";
  }
}

TEST_P(ExecutionPathsTest, RunJobManagerAndSlurmTaskGiveTheSameResultAndExports) {
  const v1::JobSpec source = CaseSpec(GetParam());
  std::unique_ptr<ModelStore> models = *ModelStore::Open(FreshDb("plan"));
  const v1::JobSpec spec = JobToRun(source, ModelRegistry(models.get()));
  ASSERT_FALSE(spec.model().empty());

  const PathOutput run = RunBinary(spec);
  ASSERT_TRUE(run.ok) << "gaga-server run: " << run.error;
  const PathOutput manager = RunJobManager(spec);
  ASSERT_TRUE(manager.ok) << "job manager: " << manager.error;
  const PathOutput task = RunTask(spec);
  ASSERT_TRUE(task.ok) << "gaga-server task: " << task.error;

  // An explore-only job exports only its provenance sidecar.
  EXPECT_EQ(run.exports.size() == 1 && run.exports.count("provenance.json") == 1, spec.explore_only())
      << "exports: " << run.result.exports_size();
  EXPECT_EQ(run.result.model(), spec.model().size() == 64 ? kUploadName : spec.model());
  ExpectSame("run vs job manager", run, manager);
  ExpectSame("run vs Slurm task", run, task);
}

INSTANTIATE_TEST_SUITE_P(Table, ExecutionPathsTest, ::testing::ValuesIn(kCases),
                         [](const ::testing::TestParamInfo<Case>& p) { return std::string(p.param.name); });

// Every field path of `d` ("quad.hind.duty_factor"), recursing into gaga.v1
// messages; a message already on the path (JobSpec.base) counts as one field.
void FieldPaths(const pb::Descriptor* d, const std::string& prefix, std::set<const pb::Descriptor*> on_path,
                std::set<std::string>* out) {
  on_path.insert(d);
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    const std::string path = prefix + f->name();
    const pb::Descriptor* m = f->message_type();
    if (m && m->file()->package() == "gaga.v1" && !on_path.contains(m)) {
      FieldPaths(m, path + ".", on_path, out);
    } else {
      out->insert(path);
    }
  }
}

// The field paths set in `m` (every element of a repeated message).
void SetPaths(const pb::Message& m, const std::string& prefix, std::set<std::string>* out) {
  std::vector<const pb::FieldDescriptor*> fields;
  m.GetReflection()->ListFields(m, &fields);
  for (const pb::FieldDescriptor* f : fields) {
    const std::string path = prefix + f->name();
    out->insert(path);
    if (!f->message_type() || f->message_type()->file()->package() != "gaga.v1") continue;
    if (f->is_repeated()) {
      for (int i = 0; i < m.GetReflection()->FieldSize(m, f); ++i)
        SetPaths(m.GetReflection()->GetRepeatedMessage(m, f, i), path + ".", out);
    } else {
      SetPaths(m.GetReflection()->GetMessage(m, f), path + ".", out);
    }
  }
}

TEST(ExecutionPathsTable, SetsEveryFieldOfJobSpec) {
  std::set<std::string> all, set;
  FieldPaths(v1::JobSpec::descriptor(), "", {}, &all);
  for (const Case& c : kCases) SetPaths(CaseSpec(c), "", &set);
  std::vector<std::string> missing;
  for (const std::string& path : all)
    if (!set.contains(path)) missing.push_back(path);
  EXPECT_TRUE(missing.empty()) << "JobSpec fields no case of kCases sets: " << absl::StrJoin(missing, ", ");
  EXPECT_GT(all.size(), 60u) << "the walk found too few fields: " << absl::StrJoin(all, ", ");
}

TEST(ExecutionPathsTable, TheWallClockFieldsAreFieldsOfJobResult) {
  for (const char* path : kWallClockFields) {
    v1::JobResult empty;
    EXPECT_TRUE(ClearPath(&empty, absl::StrSplit(path, '.'))) << path;
    EXPECT_EQ(empty.ByteSizeLong(), 0u) << path << ": clearing created a submessage";
  }
}

}  // namespace
}  // namespace gaga
