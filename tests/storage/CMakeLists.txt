find_package(SQLite3 REQUIRED)
add_executable(stage_cache_test stage_cache_test.cc)
target_link_libraries(stage_cache_test PRIVATE gaga_storage gaga_translate SQLite::SQLite3 GTest::gtest_main gaga_warnings)
gtest_discover_tests(stage_cache_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS storage)

add_executable(model_store_test model_store_test.cc)
target_link_libraries(model_store_test PRIVATE gaga_storage GTest::gtest_main gaga_warnings)
gtest_discover_tests(model_store_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS storage)
