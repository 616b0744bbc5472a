// A SQLite file path for one test under the system temp directory, removed
// (with its -wal and -shm companions) before use and when the object goes.
// Close every connection to it first.
#ifndef GAGA_TESTS_STORAGE_TEMP_DB_H_
#define GAGA_TESTS_STORAGE_TEMP_DB_H_

#include <unistd.h>

#include <filesystem>
#include <string>

namespace gaga {

class TempDbFile {
 public:
  explicit TempDbFile(const std::string& stem)
      : path_((std::filesystem::temp_directory_path() / (stem + "_" + std::to_string(::getpid()) + ".db")).string()) {
    Remove();
  }
  ~TempDbFile() { Remove(); }
  TempDbFile(const TempDbFile&) = delete;
  TempDbFile& operator=(const TempDbFile&) = delete;
  const std::string& path() const { return path_; }

 private:
  void Remove() const {
    for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path_ + suffix);
  }
  std::string path_;
};

}  // namespace gaga

#endif  // GAGA_TESTS_STORAGE_TEMP_DB_H_
