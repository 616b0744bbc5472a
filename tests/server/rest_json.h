// JSON helpers for tests that drive a real gaga-server over REST: parse a
// resource (unknown fields ignored), submit a job spec, read a job.
#ifndef GAGA_TESTS_SERVER_REST_JSON_H_
#define GAGA_TESTS_SERVER_REST_JSON_H_

#include <string>

#include <gtest/gtest.h>

#include "gaga/v1/job.pb.h"
#include "gaga/v1/service.pb.h"
#include "google/protobuf/util/json_util.h"
#include "tests/server/http_client.h"

namespace gaga::testing {

template <typename M>
M Parse(const std::string& json) {
  M m;
  google::protobuf::util::JsonParseOptions o;
  o.ignore_unknown_fields = true;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(json, &m, o).ok()) << json;
  return m;
}

// POST /v1/jobs`query` (e.g. "?priority=5"); the new job's id.
inline std::string Submit(int port, const std::string& spec, const std::string& query = "") {
  const auto r = HttpCall(port, "POST", "/v1/jobs" + query, spec);
  EXPECT_EQ(r.status, 200) << r.body;
  return Parse<v1::Job>(r.body).id();
}

// GET /v1/jobs/{id}.
inline v1::Job GetJob(int port, const std::string& id) {
  const auto r = HttpCall(port, "GET", "/v1/jobs/" + id);
  EXPECT_EQ(r.status, 200) << id << ": " << r.body;
  return Parse<v1::Job>(r.body);
}

// What legitimately differs between two runs of one spec: wall times, cache hits.
inline v1::JobResult Stripped(v1::JobResult r) {
  r.mutable_explore()->clear_seconds();
  r.mutable_organize()->clear_seconds();
  r.mutable_gait()->clear_find_path_seconds();
  r.mutable_gait()->clear_optimum_seconds();
  r.mutable_gait()->clear_animate_seconds();
  for (auto& s : *r.mutable_stages()) s.clear_seconds(), s.clear_cached();
  r.clear_provenance();  // when and where it ran (server/run/provenance.h)
  return r;
}

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_REST_JSON_H_
