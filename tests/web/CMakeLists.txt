# The dashboard in a real browser (Debian's chromium driven by playwright-core)
# against a real gaga-server on loopback ports with a temp SQLite file. Exit 77
# (skipped) when node, chromium or web/node_modules is missing, except under
# CI=true, where a missing prerequisite fails. Screenshots of every view are
# kept under ${CMAKE_CURRENT_BINARY_DIR}/artifacts/.
# web_params: the submit form's field paths, ranges and defaults
# (web/src/params.js) against proto/gaga/v1/job.proto; node only.
if(GAGA_NODE)
  add_test(NAME web_dashboard
           COMMAND ${GAGA_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/dashboard_test.mjs
                   --server $<TARGET_FILE:gaga-server> --web-dir ${PROJECT_SOURCE_DIR}/web
                   --artifacts ${CMAKE_CURRENT_BINARY_DIR}/artifacts)
  add_test(NAME web_params
           COMMAND ${GAGA_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/params_test.mjs
                   --proto ${PROJECT_SOURCE_DIR}/proto/gaga/v1/job.proto --web-dir ${PROJECT_SOURCE_DIR}/web)
  set_tests_properties(web_params PROPERTIES LABELS web TIMEOUT 60)
else()
  add_test(NAME web_dashboard
           COMMAND sh -c "echo 'node not found: the dashboard browser tests are skipped'; if [ -n \"$CI\" ]; then exit 1; fi; exit 77")
endif()
set_tests_properties(web_dashboard PROPERTIES LABELS web RESOURCE_LOCK gaga_server SKIP_RETURN_CODE 77 TIMEOUT 600)
