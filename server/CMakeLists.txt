# server/: translates between the proto and core/storage, and runs jobs.
# One folder per library; dependencies run down this list:
#   spec/  gaga_spec   model files, spec validation and resolution, studies' plans
#   run/   gaga_run    one job through the stages and the stage cache, provenance
#   jobs/  gaga_jobs   the job manager, executors, study parents, the job log
#   api/   gaga_api    gRPC and REST handlers, the static route
#   spool/ gaga_spool  the Slurm spool and `gaga-server task`
#   slurm/ gaga_slurm  the Slurm executor (sbatch, squeue, scancel)

# The five built-in models, embedded so an installed binary needs no data dir.
set(GAGA_MODEL_FILES
  ${PROJECT_SOURCE_DIR}/models/apatosaurus.textproto
  ${PROJECT_SOURCE_DIR}/models/dog.textproto
  ${PROJECT_SOURCE_DIR}/models/reptile.textproto
  ${PROJECT_SOURCE_DIR}/models/triceratops.textproto
  ${PROJECT_SOURCE_DIR}/models/tyrannosaurus.textproto)
set(EMBEDDED ${CMAKE_CURRENT_BINARY_DIR}/builtin_models.cc)
string(REPLACE ";" "|" GAGA_MODEL_LIST "${GAGA_MODEL_FILES}")
add_custom_command(
  OUTPUT ${EMBEDDED}
  COMMAND ${CMAKE_COMMAND} "-DMODELS=${GAGA_MODEL_LIST}" -DOUT=${EMBEDDED}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/spec/embed_models.cmake
  DEPENDS ${GAGA_MODEL_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/spec/embed_models.cmake
  COMMENT "Embedding built-in models"
  VERBATIM)

# Build facts for result provenance (server/provenance.h), fixed at configure
# time: the git commit when configured from a checkout (none without .git or
# git), whether tracked files had local changes, the compiler and the flags.
set(GAGA_GIT_COMMIT "")
set(GAGA_GIT_DIRTY 0)
find_package(Git QUIET)
if(GIT_FOUND)
  execute_process(COMMAND ${GIT_EXECUTABLE} rev-parse HEAD WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                  RESULT_VARIABLE git_rc OUTPUT_VARIABLE git_head OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(git_rc EQUAL 0)
    set(GAGA_GIT_COMMIT "${git_head}")
    execute_process(COMMAND ${GIT_EXECUTABLE} status --porcelain --untracked-files=no
                    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE git_status ERROR_QUIET)
    if(NOT git_status STREQUAL "")
      set(GAGA_GIT_DIRTY 1)
    endif()
  endif()
endif()
string(TOUPPER "${CMAKE_BUILD_TYPE}" gaga_build_type_upper)
string(STRIP "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${gaga_build_type_upper}}" GAGA_CXX_FLAGS)
configure_file(run/build_info.h.in ${CMAKE_CURRENT_BINARY_DIR}/gaga_build_info.h @ONLY)

# Model files, job specs and study plans: proto <-> core.
add_library(gaga_spec
  spec/model_io.cc
  spec/job_spec.cc
  spec/model_registry.cc
  spec/job_options.cc
  spec/json_strict.cc
  spec/study.cc
  ${EMBEDDED})
target_include_directories(gaga_spec PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_spec
  PUBLIC gaga_core gaga_proto gaga_storage gaga_common absl::status absl::statusor absl::time
  PRIVATE spdlog::spdlog gaga_warnings)

# One job through its stages, with the stage cache; provenance and reproduction.
add_library(gaga_run
  run/job_runner.cc
  run/cache_keys.cc
  run/single_flight.cc
  run/provenance.cc
  run/reproduce.cc
  run/methods.cc)
target_include_directories(gaga_run PUBLIC ${PROJECT_SOURCE_DIR} PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(gaga_run
  PUBLIC gaga_spec gaga_core gaga_proto gaga_storage absl::status absl::statusor absl::time
  PRIVATE spdlog::spdlog gaga_warnings)

# Jobs: the job manager, executors, study parents, the job log.
add_library(gaga_jobs
  jobs/job_manager.cc
  jobs/executor.cc
  jobs/provenance_service.cc
  jobs/study_runner.cc
  jobs/study_batch.cc
  jobs/job_log.cc)
target_include_directories(gaga_jobs PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_jobs
  PUBLIC gaga_run gaga_storage gaga_proto
  PRIVATE spdlog::spdlog gaga_warnings)

# The gRPC and REST handlers and the static route of the REST front.
add_library(gaga_api
  api/grpc_service.cc
  api/http_service.cc
  api/static_route.cc
  api/catalog.cc
  api/job_space.cc
  api/export_headers.cc
  api/http_delivery.cc)
target_include_directories(gaga_api PUBLIC ${PROJECT_SOURCE_DIR})
find_package(ZLIB REQUIRED)  # gzip content coding of REST responses
target_link_libraries(gaga_api
  PUBLIC gaga_jobs gaga_proto gaga_common gRPC::grpc++
  PRIVATE ZLIB::ZLIB spdlog::spdlog gaga_warnings)

# The Slurm spool and the task side of the Slurm executor (`gaga-server task`).
add_library(gaga_spool spool/spool.cc)
target_include_directories(gaga_spool PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_spool
  PUBLIC gaga_run gaga_storage gaga_proto
  PRIVATE spdlog::spdlog gaga_warnings)

# The Slurm executor (`serve --executor slurm`): sbatch/squeue/scancel, task
# records, the poller, and the array API for studies.
add_library(gaga_slurm
  slurm/slurm_executor.cc
  slurm/slurm_submit.cc
  slurm/slurm_poll.cc
  slurm/slurm_run.cc
  slurm/slurm_settings.cc
  slurm/sbatch_command.cc
  slurm/task_files.cc
  slurm/slurm_commands.cc)
target_include_directories(gaga_slurm PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_slurm
  PUBLIC gaga_spool gaga_jobs gaga_storage gaga_proto
  PRIVATE spdlog::spdlog gaga_warnings)

add_executable(gaga-server main.cc)
target_compile_definitions(gaga-server PRIVATE GAGA_WEB_DIR="${PROJECT_SOURCE_DIR}/web")
target_link_libraries(gaga-server PRIVATE gaga_api gaga_jobs gaga_run gaga_spool gaga_slurm gaga_common
                      gRPC::grpc++_reflection CLI11::CLI11 spdlog::spdlog gaga_warnings)
