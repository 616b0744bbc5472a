# server/: translates between the proto and core/storage, and runs jobs.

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
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_models.cmake
  DEPENDS ${GAGA_MODEL_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_models.cmake
  COMMENT "Embedding built-in models"
  VERBATIM)

# Proto <-> core translation: model files, job specs, results.
add_library(gaga_translate
  model_io.cc
  job_spec.cc
  job_runner.cc
  model_registry.cc
  single_flight.cc
  job_options.cc
  json_strict.cc
  study.cc
  ${EMBEDDED})
target_include_directories(gaga_translate PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_translate
  PUBLIC gaga_core gaga_proto gaga_storage absl::status absl::statusor
  PRIVATE spdlog::spdlog gaga_warnings)

# Jobs and the gRPC service.
add_library(gaga_service job_manager.cc executor.cc study_runner.cc job_log.cc grpc_service.cc http_service.cc catalog.cc job_space.cc)
target_include_directories(gaga_service PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_service
  PUBLIC gaga_translate gaga_storage gaga_proto gRPC::grpc++
  PRIVATE spdlog::spdlog gaga_warnings)

# The Slurm spool and the task side of the Slurm executor (`gaga-server task`).
add_library(gaga_spool spool.cc)
target_include_directories(gaga_spool PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_spool
  PUBLIC gaga_translate gaga_storage gaga_proto
  PRIVATE spdlog::spdlog gaga_warnings)

# The Slurm executor (`serve --executor slurm`): sbatch/squeue/scancel, task
# records, the poller, and the array API for studies.
add_library(gaga_slurm slurm_executor.cc slurm_commands.cc)
target_include_directories(gaga_slurm PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_slurm
  PUBLIC gaga_spool gaga_service gaga_storage gaga_proto
  PRIVATE spdlog::spdlog gaga_warnings)

add_executable(gaga-server main.cc)
target_compile_definitions(gaga-server PRIVATE GAGA_WEB_DIR="${PROJECT_SOURCE_DIR}/web")
target_link_libraries(gaga-server PRIVATE gaga_service gaga_translate gaga_spool gaga_slurm gaga_summary gRPC::grpc++_reflection CLI11::CLI11
                      spdlog::spdlog gaga_warnings)
# The static route of the REST front (the dashboard files).
target_sources(gaga_service PRIVATE static_route.cc)
