# Core tests link gaga_core and GoogleTest only.
function(gaga_core_test name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE gaga_core GTest::gtest_main gaga_warnings)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS core)
endfunction()

gaga_core_test(math_test)
gaga_core_test(kinematics_test)
gaga_core_test(explore_test)
gaga_core_test(model_validate_test)
