# storage/: SQLite. The stage cache, job records and uploaded models (one file).
find_package(SQLite3 REQUIRED)
find_package(OpenSSL REQUIRED)
add_library(gaga_storage sqlite_util.cc stage_cache.cc space_codec.cc job_store.cc backup.cc model_store.cc slurm_task_store.cc)
target_include_directories(gaga_storage PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_storage
  PUBLIC gaga_core absl::status absl::statusor
  PRIVATE SQLite::SQLite3 OpenSSL::Crypto spdlog::spdlog gaga_warnings)
