# deploy/: the systemd unit, backup and restore against a real server, and
# Slurm tests on a real one-node cluster.

# systemd-analyze verify on the unit (skips without systemd-analyze).
add_test(NAME systemd_unit_verify
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/systemd_verify.sh
                 ${PROJECT_SOURCE_DIR}/deploy/systemd/gaga-server.service $<TARGET_FILE:gaga-server>)
set_tests_properties(systemd_unit_verify PROPERTIES SKIP_RETURN_CODE 77 LABELS deploy)

add_executable(backup_restore_test backup_restore_test.cc)
target_link_libraries(backup_restore_test PRIVATE gaga_proto GTest::gtest_main Threads::Threads gaga_warnings)
target_include_directories(backup_restore_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(backup_restore_test PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
add_dependencies(backup_restore_test gaga-server)
gtest_discover_tests(backup_restore_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS deploy RESOURCE_LOCK gaga_server)

# The one-node Slurm cluster as a ctest fixture: any test with
# FIXTURES_REQUIRED slurm gets munged, slurmctld and slurmd started before it
# and stopped after the last one. Both scripts exit 77 (skipped) when Slurm is
# not installed, and the tests then skip themselves.
set(GAGA_SLURM_ENV "SLURM_CONF=/var/tmp/gaga-slurm/slurm.conf")
add_test(NAME slurm_start COMMAND ${PROJECT_SOURCE_DIR}/deploy/slurm/start-local.sh)
set_tests_properties(slurm_start PROPERTIES FIXTURES_SETUP slurm SKIP_RETURN_CODE 77 LABELS slurm TIMEOUT 120)
add_test(NAME slurm_stop COMMAND ${PROJECT_SOURCE_DIR}/deploy/slurm/stop-local.sh)
set_tests_properties(slurm_stop PROPERTIES FIXTURES_CLEANUP slurm SKIP_RETURN_CODE 77 LABELS slurm)

# A test on the cluster: <name>.cc linked with LIBS, against gaga-server (and
# with CLIENT the gaga CLI and the source tree), needing the "slurm" fixture.
function(gaga_slurm_test name)
  cmake_parse_arguments(ARG "CLIENT" "" "LIBS" ${ARGN})
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main gaga_warnings)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
  add_dependencies(${name} gaga-server)
  if(ARG_CLIENT)
    target_compile_definitions(${name} PRIVATE GAGA_CLIENT_BIN="$<TARGET_FILE:gaga>"
                               GAGA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    add_dependencies(${name} gaga)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
                       PROPERTIES LABELS slurm FIXTURES_REQUIRED slurm RESOURCE_LOCK gaga_server
                                  ENVIRONMENT "${GAGA_SLURM_ENV}" TIMEOUT 300)
endfunction()

gaga_slurm_test(slurm_test LIBS gaga_spool)
# serve --executor slurm through REST, and the executor's array API directly.
gaga_slurm_test(slurm_executor_test CLIENT LIBS gaga_proto Threads::Threads)
gaga_slurm_test(slurm_array_test LIBS gaga_slurm)
# A study through serve --executor slurm: its children as one array.
gaga_slurm_test(slurm_study_test LIBS gaga_proto Threads::Threads)
