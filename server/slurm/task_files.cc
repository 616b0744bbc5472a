#include "server/slurm/task_files.h"

#include <deque>
#include <fstream>
#include <sstream>

#include "absl/strings/str_join.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "server/slurm/slurm_commands.h"

namespace gaga {

std::string LogTail(const std::filesystem::path& path, int n) {
  std::ifstream in(path);
  if (!in) return "";
  std::deque<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    line = TrimOutput(line);
    if (line.empty()) continue;
    lines.push_back(line.substr(0, 300));
    if (static_cast<int>(lines.size()) > n) lines.pop_front();
  }
  return absl::StrJoin(lines, " | ");
}

bool ReadProgress(const std::filesystem::path& path, std::string* stage, double* fraction) {
  std::ifstream in(path);
  if (!in) return false;
  std::stringstream ss;
  ss << in.rdbuf();
  google::protobuf::Struct s;
  if (!google::protobuf::util::JsonStringToMessage(ss.str(), &s).ok()) return false;
  auto st = s.fields().find("stage");
  auto fr = s.fields().find("fraction");
  if (st == s.fields().end() || st->second.string_value().empty()) return false;
  *stage = st->second.string_value();
  *fraction = fr == s.fields().end() ? 0.0 : fr->second.number_value();
  return true;
}

const char* StageLiteral(const std::string& s) {
  for (const char* k : {"explore", "explore_fore", "organize", "organize_fore", "explore_trunk", "trunk_constraint",
                        "find_path", "refine", "animate"})
    if (s == k) return k;
  return nullptr;
}

}  // namespace gaga
