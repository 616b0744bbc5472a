// REST against a real gaga-server process on loopback ports (a real SQLite
// file, a real HTTP client): the job flow, precise errors for bad input, the
// static page, and a SIGKILL during a job followed by a restart that finishes it.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <regex>
#include <thread>

#include <gtest/gtest.h>

#include "tests/server/http_client.h"
#include "tests/server/server_process.h"
#include "tests/server/source_file.h"
#include "tests/server/temp_dir_test.h"

namespace {

using gaga::testing::HttpCall;
using gaga::testing::HttpReply;
using gaga::testing::RenamedTyrannosaurus;
using gaga::testing::ReplaceFirst;
using gaga::testing::ServerProcess;

std::string Field(const std::string& json, const std::string& key) {
  std::smatch m;
  std::regex re("\"" + key + "\":\\s*\"([^\"]*)\"");
  return std::regex_search(json, m, re) ? std::string(m[1]) : "";
}

class HttpTest : public gaga::testing::TempDirTest {
 protected:
  std::string WaitState(int port, const std::string& id, const std::string& until, double timeout_s) {
    const auto t0 = std::chrono::steady_clock::now();
    std::string state;
    while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < timeout_s) {
      state = Field(HttpCall(port, "GET", "/v1/jobs/" + id).body, "state");
      if (state == until || state == "FAILED" || state == "CANCELLED" || state == "SUCCEEDED") break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return state;
  }
};

constexpr char kSmallJob[] = R"({"model": "tyrannosaurus", "explore": {"angular_resolution_deg": 8},
                                 "ga": {"population": 200, "iterations": 300}})";

TEST_F(HttpTest, JobFlowOverRest) {
  ServerProcess server(Db());
  server.Start();
  const HttpReply submitted = HttpCall(server.port(), "POST", "/v1/jobs?request_id=r1", kSmallJob);
  ASSERT_EQ(submitted.status, 200) << submitted.body;
  const std::string id = Field(submitted.body, "id");
  ASSERT_EQ(id.size(), 16u);
  // Idempotent.
  EXPECT_EQ(Field(HttpCall(server.port(), "POST", "/v1/jobs?request_id=r1", kSmallJob).body, "id"), id);
  EXPECT_EQ(WaitState(server.port(), id, "SUCCEEDED", 60), "SUCCEEDED");
  const HttpReply result = HttpCall(server.port(), "GET", "/v1/jobs/" + id + "/result");
  EXPECT_EQ(result.status, 200);
  EXPECT_NE(result.body.find("\"fitness\""), std::string::npos);
  const HttpReply svg = HttpCall(server.port(), "GET", "/v1/jobs/" + id + "/exports/trackway.svg");
  EXPECT_EQ(svg.status, 200);
  EXPECT_EQ(svg.content_type, "image/svg+xml");
  const HttpReply list = HttpCall(server.port(), "GET", "/v1/jobs?page_size=1&state=SUCCEEDED");
  EXPECT_EQ(Field(list.body, "id"), id);
  EXPECT_EQ(HttpCall(server.port(), "GET", "/healthz").status, 200);
  const HttpReply page = HttpCall(server.port(), "GET", "/");
  EXPECT_EQ(page.status, 200);
  EXPECT_NE(page.content_type.find("text/html"), std::string::npos);
  // Models and cache resources.
  const HttpReply models = HttpCall(server.port(), "GET", "/v1/models");
  EXPECT_NE(models.body.find("\"tyrannosaurus\""), std::string::npos);
  EXPECT_EQ(HttpCall(server.port(), "GET", "/v1/models/dog").status, 200);
  EXPECT_EQ(HttpCall(server.port(), "GET", "/v1/models/stegosaurus").status, 404);
  const HttpReply bad = HttpCall(server.port(), "POST", "/v1/models:validate", "name: \"x\"\nhind {\n  colour: 1\n}\n");
  EXPECT_EQ(bad.status, 200);
  EXPECT_NE(bad.body.find("\"line\":3"), std::string::npos) << bad.body;
  EXPECT_NE(bad.body.find("colour"), std::string::npos);
  const HttpReply cache = HttpCall(server.port(), "GET", "/v1/cache");
  EXPECT_NE(cache.body.find("\"stage\":\"explore\""), std::string::npos) << cache.body;
  // Cancelling a finished job is an illegal transition; deleting it works once.
  EXPECT_EQ(HttpCall(server.port(), "POST", "/v1/jobs/" + id + ":cancel").status, 409);
  EXPECT_EQ(HttpCall(server.port(), "DELETE", "/v1/jobs/" + id).status, 200);
  EXPECT_EQ(HttpCall(server.port(), "GET", "/v1/jobs/" + id).status, 404);
}

TEST_F(HttpTest, BadInputGetsPreciseErrorsAndLeavesTheServerWorking) {
  ServerProcess server(Db());
  server.Start();
  const int p = server.port();
  const HttpReply malformed = HttpCall(p, "POST", "/v1/jobs", R"({"model": "dog",)");
  EXPECT_EQ(malformed.status, 400);
  EXPECT_NE(malformed.body.find("\"status\": \"INVALID_ARGUMENT\""), std::string::npos) << malformed.body;
  const HttpReply unknown_model = HttpCall(p, "POST", "/v1/jobs", R"({"model": "stegosaurus"})");
  EXPECT_EQ(unknown_model.status, 404);
  const HttpReply range = HttpCall(p, "POST", "/v1/jobs", R"({"model": "dog", "ga": {"population": 1}})");
  EXPECT_EQ(range.status, 400);
  EXPECT_NE(range.body.find("\"field\": \"ga.population\""), std::string::npos) << range.body;
  const HttpReply type = HttpCall(p, "POST", "/v1/jobs", R"({"model": "dog", "ga": {"population": "many"}})");
  EXPECT_EQ(type.status, 400);
  EXPECT_NE(type.body.find("ga.population"), std::string::npos) << type.body;
  const HttpReply unknown_field = HttpCall(p, "POST", "/v1/jobs", R"({"model": "dog", "colour": "red"})");
  EXPECT_EQ(unknown_field.status, 400);
  EXPECT_NE(unknown_field.body.find("\"field\": \"colour\""), std::string::npos) << unknown_field.body;
  const HttpReply big = HttpCall(p, "POST", "/v1/jobs", std::string(2 << 20, ' '));
  EXPECT_EQ(big.status, 413);
  EXPECT_NE(big.body.find("RESOURCE_EXHAUSTED"), std::string::npos);
  EXPECT_EQ(HttpCall(p, "GET", "/v1/jobs/nope").status, 404);
  // Still working.
  const HttpReply ok = HttpCall(p, "POST", "/v1/jobs", kSmallJob);
  ASSERT_EQ(ok.status, 200);
  EXPECT_EQ(WaitState(p, Field(ok.body, "id"), "SUCCEEDED", 60), "SUCCEEDED");
}

TEST_F(HttpTest, ATokenIsRequiredForStateChangingCallsWhenConfigured) {
  ServerProcess server(Db(), "s3cret");
  server.Start();
  const HttpReply anonymous = HttpCall(server.port(), "POST", "/v1/jobs", kSmallJob);
  EXPECT_EQ(anonymous.status, 401);
  EXPECT_NE(anonymous.body.find("UNAUTHENTICATED"), std::string::npos);
  EXPECT_EQ(HttpCall(server.port(), "POST", "/v1/jobs", kSmallJob, "wrong").status, 401);
  const HttpReply ok = HttpCall(server.port(), "POST", "/v1/jobs", kSmallJob, "s3cret");
  ASSERT_EQ(ok.status, 200);
  // Reads stay open.
  EXPECT_EQ(HttpCall(server.port(), "GET", "/v1/jobs/" + Field(ok.body, "id")).status, 200);
  EXPECT_EQ(HttpCall(server.port(), "DELETE", "/v1/jobs/" + Field(ok.body, "id")).status, 401);
}

TEST_F(HttpTest, SigkillDuringAJobThenRestartCompletesIt) {
  ServerProcess server(Db());
  server.Start();
  // Long enough to be caught running: the Apatosaurus forelimb at 4.5 deg.
  const HttpReply r = HttpCall(server.port(), "POST", "/v1/jobs",
                       R"({"model": "apatosaurus", "limb": "fore", "explore": {"angular_resolution_deg": 4.5},
                           "ga": {"population": 200, "iterations": 200}})");
  ASSERT_EQ(r.status, 200);
  const std::string id = Field(r.body, "id");
  EXPECT_EQ(WaitState(server.port(), id, "RUNNING", 30), "RUNNING");
  server.Kill(SIGKILL);
  server.Start();
  EXPECT_EQ(WaitState(server.port(), id, "SUCCEEDED", 120), "SUCCEEDED");
}

}  // namespace

namespace {

// The 1-based line of the first occurrence of `needle` in `text` (0 if absent).
int LineOf(const std::string& text, const std::string& needle) {
  const size_t at = text.find(needle);
  if (at == std::string::npos) return 0;
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n'));
}

}  // namespace

TEST_F(HttpTest, ModelUploadListGetDeleteAndAJobOnTheUploadedModel) {
  ServerProcess server(Db());
  server.Start();
  const int p = server.port();
  const std::string rex = RenamedTyrannosaurus("rex_upload");
  const HttpReply up = HttpCall(p, "POST", "/v1/models", rex);
  ASSERT_EQ(up.status, 200) << up.body;
  EXPECT_EQ(Field(up.body, "name"), "rex_upload");
  const std::string sha = Field(up.body, "sha256");
  ASSERT_EQ(sha.size(), 64u) << up.body;
  EXPECT_EQ(up.body.find("\"builtin\":true"), std::string::npos);
  // Uploading the same file again under the same name is idempotent.
  EXPECT_EQ(Field(HttpCall(p, "POST", "/v1/models", rex).body, "sha256"), sha);
  // Listed after the built-ins, marked uploaded, with its hash.
  const HttpReply list = HttpCall(p, "GET", "/v1/models");
  EXPECT_LT(list.body.find("\"tyrannosaurus\""), list.body.find("\"rex_upload\"")) << list.body;
  EXPECT_NE(list.body.find("\"builtin\":true"), std::string::npos);
  EXPECT_NE(list.body.find(sha), std::string::npos);
  // Get by name and by hash.
  const HttpReply by_hash = HttpCall(p, "GET", "/v1/models/" + sha);
  EXPECT_EQ(by_hash.status, 200);
  EXPECT_EQ(Field(by_hash.body, "name"), "rex_upload");
  EXPECT_EQ(HttpCall(p, "GET", "/v1/models/rex_upload").status, 200);

  // A job on the uploaded model, by name; by hash the spec validates too.
  const HttpReply job = HttpCall(p, "POST", "/v1/jobs", R"({"model": "rex_upload", "explore": {"angular_resolution_deg": 8},
                                                             "ga": {"population": 200, "iterations": 300}})");
  ASSERT_EQ(job.status, 200) << job.body;
  EXPECT_EQ(WaitState(p, Field(job.body, "id"), "SUCCEEDED", 60), "SUCCEEDED");
  const HttpReply result = HttpCall(p, "GET", "/v1/jobs/" + Field(job.body, "id") + "/result");
  EXPECT_EQ(Field(result.body, "model"), "rex_upload");
  const HttpReply by_hash_job = HttpCall(p, "POST", "/v1/jobs", R"({"model": ")" + sha + R"(", "explore_only": true})");
  EXPECT_EQ(by_hash_job.status, 200) << by_hash_job.body;

  // An invalid file: every problem with its field, line and column, nothing stored.
  std::string broken = ReplaceFirst(rex, "base { r_deg: [0, 0, 0] t_cm: [4, 5, 6] }", "base { r_deg: [0, 0] t_cm: [4, 5, 6] }");
  broken = ReplaceFirst(broken, "max { r_deg: [0, 5, 0] t_cm: [0, 0, 0] }", "max { r_deg: [0, 5, 0, 1] t_cm: [0, 0, 0] }");
  broken = ReplaceFirst(broken, "name: \"rex_upload\"", "name: \"rex_broken\"");
  const HttpReply bad = HttpCall(p, "POST", "/v1/models", broken);
  EXPECT_EQ(bad.status, 400) << bad.body;
  const int line1 = LineOf(broken, "base { r_deg: [0, 0] t_cm");
  const int line2 = LineOf(broken, "max { r_deg: [0, 5, 0, 1]");
  ASSERT_GT(line1, 40);
  EXPECT_NE(bad.body.find("\"field\": \"hind.joints[0].base.r_deg\""), std::string::npos) << bad.body;
  EXPECT_NE(bad.body.find("\"line\": " + std::to_string(line1) + ","), std::string::npos) << bad.body;
  EXPECT_NE(bad.body.find("\"field\": \"hind.joints[0].fdofs[1].max.r_deg\""), std::string::npos) << bad.body;
  EXPECT_NE(bad.body.find("\"line\": " + std::to_string(line2) + ","), std::string::npos) << bad.body;
  const HttpReply syntax = HttpCall(p, "POST", "/v1/models?name=x", "name: \"x\"\nhind {\n  colour: 1\n}\n");
  EXPECT_EQ(syntax.status, 400);
  EXPECT_NE(syntax.body.find("\"line\": 3,"), std::string::npos) << syntax.body;
  EXPECT_EQ(HttpCall(p, "GET", "/v1/models/rex_broken").status, 404);
  // Names: a built-in's is taken; a path-like one is refused.
  EXPECT_EQ(HttpCall(p, "POST", "/v1/models?name=dog", rex).status, 409);
  EXPECT_EQ(HttpCall(p, "POST", "/v1/models?name=Rex-1", rex).status, 400);

  // Delete: built-ins cannot be, unknown ones are 404, the upload goes.
  const HttpReply builtin = HttpCall(p, "DELETE", "/v1/models/dog");
  EXPECT_EQ(builtin.status, 409);
  EXPECT_NE(builtin.body.find("FAILED_PRECONDITION"), std::string::npos);
  EXPECT_EQ(HttpCall(p, "DELETE", "/v1/models/nope").status, 404);
  EXPECT_EQ(HttpCall(p, "DELETE", "/v1/models/rex_upload").status, 200);
  EXPECT_EQ(HttpCall(p, "GET", "/v1/models/rex_upload").status, 404);
  EXPECT_EQ(HttpCall(p, "DELETE", "/v1/models/" + sha).status, 404);
  EXPECT_EQ(HttpCall(p, "POST", "/v1/jobs", R"({"model": "rex_upload"})").status, 404);
}
