# Tests of server/, one folder per server/ library; shared fixtures
# (server processes, HTTP clients, temp directories) stay at this level.
function(gaga_server_test dir name)
  add_executable(${name} ${dir}/${name}.cc)
  target_link_libraries(${name} PRIVATE gaga_run GTest::gtest_main gaga_warnings)
  target_compile_definitions(${name} PRIVATE GAGA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS server)
endfunction()

gaga_server_test(spec model_io_test)
gaga_server_test(spec job_spec_test)
gaga_server_test(spec model_registry_test)
gaga_server_test(run single_flight_test)
gaga_server_test(run job_runner_test)
gaga_server_test(run memory_cache_test)
gaga_server_test(run optimum_result_test)

add_executable(service_test api/service_test.cc)
target_link_libraries(service_test PRIVATE gaga_api GTest::gtest_main gaga_warnings)
target_compile_definitions(service_test PRIVATE GAGA_CLIENT_BIN="$<TARGET_FILE:gaga>"
                           GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>" GAGA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(service_test gaga)
# Service tests start servers and heavy jobs: never two at once on a 2-core machine.
gtest_discover_tests(service_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)

add_executable(http_test api/http_test.cc)
target_link_libraries(http_test PRIVATE GTest::gtest_main Threads::Threads gaga_warnings)
target_include_directories(http_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(http_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>"
                           GAGA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(http_test gaga-server)
gtest_discover_tests(http_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)

add_executable(spool_test spool/spool_test.cc)
target_link_libraries(spool_test PRIVATE gaga_spool GTest::gtest_main gaga_warnings)
target_compile_definitions(spool_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
add_dependencies(spool_test gaga-server)
gtest_discover_tests(spool_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# gaga-server serve as a process: health, reflection, TLS, config file, logs.
add_executable(serve_test api/serve_test.cc)
target_link_libraries(serve_test PRIVATE gaga_proto gRPC::grpc++ GTest::gtest_main gaga_warnings)
target_include_directories(serve_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(serve_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>"
                           GAGA_CLIENT_BIN="$<TARGET_FILE:gaga>" GAGA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(serve_test gaga-server gaga)
gtest_discover_tests(serve_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# GET /v1/jobs/{id}/space and JobService.GetJobSpace against a real server process.
add_executable(space_route_test api/space_route_test.cc)
target_link_libraries(space_route_test PRIVATE gaga_common gaga_proto gRPC::grpc++ GTest::gtest_main Threads::Threads gaga_warnings)
target_compile_definitions(space_route_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
add_dependencies(space_route_test gaga-server)
gtest_discover_tests(space_route_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# Quadrupedal jobs through the in-process service: result, cache reuse across phases, bad input.
add_executable(quad_job_test jobs/quad_job_test.cc)
target_link_libraries(quad_job_test PRIVATE gaga_api GTest::gtest_main gaga_warnings)
gtest_discover_tests(quad_job_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# The Slurm command helpers (a real child process, parsers), without Slurm.
add_executable(slurm_commands_test slurm/slurm_commands_test.cc)
target_link_libraries(slurm_commands_test PRIVATE gaga_slurm GTest::gtest_main gaga_warnings)
gtest_discover_tests(slurm_commands_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS server)
gaga_server_test(spec job_options_test)
# Each GA and quad range stated once in core: core and the job spec agree at the boundaries.
gaga_server_test(spec param_ranges_test)
# Study jobs: planning and metrics, and a real server process (the CLI too).
add_executable(study_test spec/study_test.cc)
target_link_libraries(study_test PRIVATE gaga_run GTest::gtest_main Threads::Threads gaga_warnings)
target_compile_definitions(study_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>"
                           GAGA_CLIENT_BIN="$<TARGET_FILE:gaga>" GAGA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(study_test gaga-server gaga)
gtest_discover_tests(study_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# --max-job-memory-mb on submit (a real server), studies and `gaga-server run`.
gaga_server_test(run job_limits_test)
add_dependencies(job_limits_test gaga-server)
# One job, three ways (gaga-server run, the job manager, gaga-server task on a
# spool written as the Slurm executor writes it): the same result and exports.
add_executable(execution_paths_test jobs/execution_paths_test.cc)
target_link_libraries(execution_paths_test PRIVATE gaga_spool gaga_api GTest::gtest_main gaga_warnings)
target_compile_definitions(execution_paths_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
add_dependencies(execution_paths_test gaga-server)
gtest_discover_tests(execution_paths_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# Provenance, reproduction and the methods paragraph: in-process runs, model
# files in a temp directory, `gaga-server run --reproduce` and `task` on a spool.
add_executable(provenance_test run/provenance_test.cc)
target_link_libraries(provenance_test PRIVATE gaga_spool gaga_run GTest::gtest_main gaga_warnings)
target_compile_definitions(provenance_test PRIVATE GAGA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
add_dependencies(provenance_test gaga-server)
gtest_discover_tests(provenance_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# Reproduce and methods on a real server process: REST and the CLI over gRPC.
add_executable(provenance_service_test api/provenance_service_test.cc)
target_link_libraries(provenance_service_test PRIVATE gaga_proto GTest::gtest_main Threads::Threads gaga_warnings)
target_include_directories(provenance_service_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(provenance_service_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>"
                           GAGA_CLIENT_BIN="$<TARGET_FILE:gaga>")
add_dependencies(provenance_service_test gaga-server gaga)
gtest_discover_tests(provenance_service_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# The job manager under faults: stages that throw, a disk that stops taking writes, jobs found RUNNING at start.
add_executable(job_faults_test jobs/job_faults_test.cc)
target_link_libraries(job_faults_test PRIVATE gaga_api GTest::gtest_main gaga_warnings)
gtest_discover_tests(job_faults_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service)
# gaga-server serve as a process under faults: SIGKILL twice while a job runs, a disk that fills up, a read-only file.
add_executable(server_faults_test jobs/server_faults_test.cc)
target_link_libraries(server_faults_test PRIVATE gaga_proto gRPC::grpc++ GTest::gtest_main Threads::Threads gaga_warnings)
target_include_directories(server_faults_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(server_faults_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>"
                           GAGA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(server_faults_test gaga-server)
gtest_discover_tests(server_faults_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# The strict JSON checker and ParseJobSpecJson's use of it.
gaga_server_test(spec json_strict_test)
# The static route against hostile paths, on a real server process.
add_executable(static_route_test api/static_route_test.cc)
target_link_libraries(static_route_test PRIVATE gaga_api GTest::gtest_main gaga_warnings)
target_include_directories(static_route_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(static_route_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
add_dependencies(static_route_test gaga-server)
gtest_discover_tests(static_route_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# REST limits on a real server process: JSON depth and syntax, query integers,
# error bodies, the descriptor limit and --max-connections.
add_executable(http_limits_test api/http_limits_test.cc)
target_link_libraries(http_limits_test PRIVATE gaga_run GTest::gtest_main Threads::Threads gaga_warnings)
target_include_directories(http_limits_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(http_limits_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
add_dependencies(http_limits_test gaga-server)
gtest_discover_tests(http_limits_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS service RESOURCE_LOCK gaga_server)
# A job's stage timings as far as it got (running, cancelled, succeeded), over a test executor.
add_executable(stage_timings_test jobs/stage_timings_test.cc)
target_link_libraries(stage_timings_test PRIVATE gaga_api GTest::gtest_main gaga_warnings)
gtest_discover_tests(stage_timings_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS server)
# Scheduling across jobs and studies over a test executor: parents hold no worker, waiting jobs lend their core.
add_executable(scheduling_test jobs/scheduling_test.cc)
target_link_libraries(scheduling_test PRIVATE gaga_api GTest::gtest_main gaga_warnings)
gtest_discover_tests(scheduling_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS server)
# API conventions checked with real consumers (Python grpcio, http.client)
# against a real server: rich gRPC errors, GetJobSpace's size bound, REST
# defaults, export headers, gzip and caching (tests/client has the fixture).
find_program(GAGA_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(GAGA_PYTHON3 NAMES python3)
if(TARGET gaga_python AND GAGA_PYTHON3)
  add_test(NAME api_conventions_test COMMAND ${GAGA_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/api/api_conventions_test.py)
  set_tests_properties(api_conventions_test PROPERTIES
    LABELS service RESOURCE_LOCK gaga_server TIMEOUT 1200
    ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/client/python:${PROJECT_SOURCE_DIR}/tests/client;GAGA_SERVER_BIN=$<TARGET_FILE:gaga-server>;PYTHONDONTWRITEBYTECODE=1")
endif()
