// Real disk faults for tests, with no mounts and no root needed:
//
//   - ScopedFileSizeLimit: this process's RLIMIT_FSIZE lowered to `bytes`
//     (SIGXFSZ ignored), so a write past that offset of any file fails with
//     EFBIG, as on a full disk; SQLite reports it as SQLITE_FULL or an I/O
//     error with that errno. Restored on destruction. Writes to pipes and
//     terminals (the test's output) are not limited.
//   - ReadOnlyFile: a file nobody may write, root included: the immutable
//     attribute (FS_IOC_SETFLAGS, what chattr +i does) when running as root,
//     where a mode does not stop writes; mode 0444 otherwise. ok() is false
//     when neither is possible here (then skip). Undone on destruction.
//
// Not thread-safe; one test thread uses them.
#ifndef GAGA_TESTS_STORAGE_DISK_FAULTS_H_
#define GAGA_TESTS_STORAGE_DISK_FAULTS_H_

#include <fcntl.h>
#include <signal.h>
#include <sys/ioctl.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <string>

// What chattr +i sets (from <linux/fs.h>, which clashes with <sys/mount.h>).
#ifndef FS_IOC_GETFLAGS
#define FS_IOC_GETFLAGS _IOR('f', 1, long)
#define FS_IOC_SETFLAGS _IOW('f', 2, long)
#endif
#ifndef FS_IMMUTABLE_FL
#define FS_IMMUTABLE_FL 0x00000010
#endif

namespace gaga::testing {

class ScopedFileSizeLimit {
 public:
  explicit ScopedFileSizeLimit(rlim_t bytes) {
    getrlimit(RLIMIT_FSIZE, &saved_);
    old_handler_ = signal(SIGXFSZ, SIG_IGN);
    const rlimit limit{bytes, saved_.rlim_max};
    setrlimit(RLIMIT_FSIZE, &limit);
  }
  ~ScopedFileSizeLimit() { Lift(); }
  ScopedFileSizeLimit(const ScopedFileSizeLimit&) = delete;
  ScopedFileSizeLimit& operator=(const ScopedFileSizeLimit&) = delete;
  // Restores the limit now (the disk has room again).
  void Lift() {
    if (lifted_) return;
    lifted_ = true;
    setrlimit(RLIMIT_FSIZE, &saved_);
    signal(SIGXFSZ, old_handler_);
  }

 private:
  rlimit saved_{};
  sighandler_t old_handler_ = SIG_DFL;
  bool lifted_ = false;
};

class ReadOnlyFile {
 public:
  explicit ReadOnlyFile(std::string path) : path_(std::move(path)) {
    if (geteuid() == 0) {
      immutable_ = SetImmutable(true);
      ok_ = immutable_;
    } else {
      ok_ = chmod(path_.c_str(), 0444) == 0;
    }
  }
  ~ReadOnlyFile() { Undo(); }
  ReadOnlyFile(const ReadOnlyFile&) = delete;
  ReadOnlyFile& operator=(const ReadOnlyFile&) = delete;
  bool ok() const { return ok_; }
  // "immutable attribute" or "mode 0444": how the file was made read-only.
  const char* how() const { return immutable_ ? "immutable attribute" : "mode 0444"; }
  void Undo() {
    if (!ok_) return;
    ok_ = false;
    if (immutable_) {
      SetImmutable(false);
    } else {
      chmod(path_.c_str(), 0644);
    }
  }

 private:
  bool SetImmutable(bool on) const {
    const int fd = open(path_.c_str(), O_RDONLY);
    if (fd < 0) return false;
    int flags = 0;
    bool done = ioctl(fd, FS_IOC_GETFLAGS, &flags) == 0;
    if (done) {
      flags = on ? (flags | FS_IMMUTABLE_FL) : (flags & ~FS_IMMUTABLE_FL);
      done = ioctl(fd, FS_IOC_SETFLAGS, &flags) == 0;
    }
    close(fd);
    return done;
  }
  std::string path_;
  bool ok_ = false, immutable_ = false;
};

}  // namespace gaga::testing

#endif  // GAGA_TESTS_STORAGE_DISK_FAULTS_H_
