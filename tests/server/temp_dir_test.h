// A GoogleTest fixture with a fresh temp directory per test: created before
// the test (removed first if a crashed run left one), removed after it. Its
// name holds the process id and the suite and test names, so suites that run
// in parallel never share one.
#ifndef GAGA_TESTS_SERVER_TEMP_DIR_TEST_H_
#define GAGA_TESTS_SERVER_TEMP_DIR_TEST_H_

#include <unistd.h>

#include <filesystem>
#include <string>

#include "gtest/gtest.h"

namespace gaga::testing {

class TempDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = std::filesystem::temp_directory_path() /
           ("gaga_" + std::string(info->test_suite_name()) + "_" + std::to_string(::getpid()) + "_" + info->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  // The SQLite file a test's server or stores use.
  std::string Db() const { return (dir_ / "gaga.db").string(); }
  std::filesystem::path dir_;
};

}  // namespace gaga::testing

#endif  // GAGA_TESTS_SERVER_TEMP_DIR_TEST_H_
