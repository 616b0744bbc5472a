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
configure_file(build_info.h.in ${CMAKE_CURRENT_BINARY_DIR}/gaga_build_info.h @ONLY)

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
  provenance.cc
  reproduce.cc
  methods.cc
  ${EMBEDDED})
target_include_directories(gaga_translate PUBLIC ${PROJECT_SOURCE_DIR} PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(gaga_translate
  PUBLIC gaga_core gaga_proto gaga_storage absl::status absl::statusor absl::time
  PRIVATE spdlog::spdlog gaga_warnings)

# Jobs and the gRPC service.
add_library(gaga_service job_manager.cc executor.cc provenance_service.cc study_runner.cc job_log.cc grpc_service.cc http_service.cc catalog.cc job_space.cc)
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
