function(gaga_server_test name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE gaga_translate GTest::gtest_main gaga_warnings)
  target_compile_definitions(${name} PRIVATE GAGA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                             GAGA_SERVER_BIN="$<TARGET_FILE:gaga-server>")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS server)
endfunction()

gaga_server_test(model_io_test)
gaga_server_test(job_spec_test)
