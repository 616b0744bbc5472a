// Models and cache resources for the API: built-in model summaries,
// validation with line/column diagnostics, and stage-cache statistics.
// Transport-agnostic (gRPC and REST call these). Thread-safe.
#ifndef GAGA_SERVER_CATALOG_H_
#define GAGA_SERVER_CATALOG_H_

#include "absl/status/statusor.h"
#include "gaga/v1/service.pb.h"
#include "storage/stage_cache.h"

namespace gaga {

absl::StatusOr<v1::ListModelsResponse> ListModels();
absl::StatusOr<v1::Model> GetModel(const std::string& name);
absl::StatusOr<v1::ValidateModelResponse> ValidateModel(const v1::ValidateModelRequest& request);
absl::StatusOr<v1::CacheStats> GetCacheStats(StageCache* cache);
absl::Status EvictCache(StageCache* cache);

}  // namespace gaga

#endif  // GAGA_SERVER_CATALOG_H_
