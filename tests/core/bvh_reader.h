// An independent BVH reader for the export tests: parses the hierarchy and
// motion of a .bvh text, and poses it for one frame the way Blender's and
// Assimp's importers do (position channels REPLACE the joint's OFFSET; the
// rotation channels compose in their listed order). Shares no code with
// core/export.cc.
#ifndef GAGA_TESTS_CORE_BVH_READER_H_
#define GAGA_TESTS_CORE_BVH_READER_H_

#include <array>
#include <cstdlib>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "tests/core/reference_math.h"

namespace gaga::bvh {

struct BvhJoint {
  std::string name;
  std::array<double, 3> offset{};
  std::vector<std::string> channels;
  std::vector<std::unique_ptr<BvhJoint>> children;
  bool end_site = false;
};

struct Bvh {
  std::unique_ptr<BvhJoint> root;
  int frames = 0;
  double frame_time = 0;
  std::vector<std::vector<double>> motion;
};

class BvhParser {
 public:
  explicit BvhParser(const std::string& text) {
    std::istringstream in(text);
    std::string tok;
    while (in >> tok) tokens_.push_back(tok);
  }

  // Fills *bvh; on a syntax error returns false with *error saying where.
  bool Parse(Bvh* bvh, std::string* error) {
    if (!Expect("HIERARCHY", error) || !Expect("ROOT", error)) return false;
    bvh->root = std::make_unique<BvhJoint>();
    if (!ParseJoint(bvh->root.get(), error)) return false;
    if (!Expect("MOTION", error) || !Expect("Frames:", error)) return false;
    bvh->frames = std::stoi(Next());
    if (!Expect("Frame", error) || !Expect("Time:", error)) return false;
    bvh->frame_time = std::stod(Next());
    const size_t channels = CountChannels(*bvh->root);
    for (int f = 0; f < bvh->frames; ++f) {
      std::vector<double> row;
      for (size_t c = 0; c < channels; ++c) {
        if (pos_ >= tokens_.size()) {
          *error = "motion data ends early at frame " + std::to_string(f);
          return false;
        }
        char* end = nullptr;
        const std::string& t = tokens_[pos_++];
        row.push_back(std::strtod(t.c_str(), &end));
        if (*end != '\0') {
          *error = "not a number: " + t;
          return false;
        }
      }
      bvh->motion.push_back(std::move(row));
    }
    if (pos_ != tokens_.size()) {
      *error = "trailing tokens after the motion data";
      return false;
    }
    return true;
  }

  static size_t CountChannels(const BvhJoint& j) {
    size_t n = j.channels.size();
    for (const auto& c : j.children) n += CountChannels(*c);
    return n;
  }

 private:
  std::string Next() { return pos_ < tokens_.size() ? tokens_[pos_++] : std::string(); }
  bool Expect(const std::string& want, std::string* error) {
    const std::string got = Next();
    if (got != want) *error = "expected '" + want + "', got '" + got + "' at token " + std::to_string(pos_);
    return got == want;
  }
  void ParseOffset(BvhJoint* j) {
    for (double& v : j->offset) v = std::stod(Next());
  }
  bool ParseJoint(BvhJoint* j, std::string* error) {
    j->name = Next();
    if (!Expect("{", error)) return false;
    while (true) {
      const std::string t = Next();
      if (t == "OFFSET") {
        ParseOffset(j);
      } else if (t == "CHANNELS") {
        const int n = std::stoi(Next());
        for (int i = 0; i < n; ++i) j->channels.push_back(Next());
      } else if (t == "JOINT") {
        j->children.push_back(std::make_unique<BvhJoint>());
        if (!ParseJoint(j->children.back().get(), error)) return false;
      } else if (t == "End") {
        if (!Expect("Site", error) || !Expect("{", error) || !Expect("OFFSET", error)) return false;
        auto site = std::make_unique<BvhJoint>();
        site->end_site = true;
        site->name = j->name + "/end";
        ParseOffset(site.get());
        if (!Expect("}", error)) return false;
        j->children.push_back(std::move(site));
      } else if (t == "}") {
        return true;
      } else {
        *error = "unexpected token '" + t + "' in joint " + j->name;
        return false;
      }
    }
  }

  std::vector<std::string> tokens_;
  size_t pos_ = 0;
};

// World transforms of every joint (and end site, "<joint>/end") at one motion
// row: local = Trans(p) * rotations in the listed channel order, where p is
// the position channels' values when the joint has any (they replace OFFSET)
// and OFFSET otherwise. Returns false on an unknown channel name.
inline bool PoseBvh(const BvhJoint& j, const refmath::Mat4& parent, const std::vector<double>& row, size_t* col,
                    std::map<std::string, refmath::Mat4>* world) {
  std::array<double, 3> t = j.offset;
  refmath::Mat4 R = refmath::Eye();
  bool ok = true;
  for (const std::string& c : j.channels) {
    const double v = row[(*col)++];
    if (c == "Xposition") t[0] = v;
    else if (c == "Yposition") t[1] = v;
    else if (c == "Zposition") t[2] = v;
    else if (c == "Xrotation") R = refmath::Mul(R, refmath::RotAxis(0, v));
    else if (c == "Yrotation") R = refmath::Mul(R, refmath::RotAxis(1, v));
    else if (c == "Zrotation") R = refmath::Mul(R, refmath::RotAxis(2, v));
    else ok = false;
  }
  const refmath::Mat4 X = refmath::Mul(parent, refmath::Mul(refmath::Trans(t), R));
  (*world)[j.name] = X;
  for (const auto& c : j.children) ok = PoseBvh(*c, X, row, col, world) && ok;
  return ok;
}

// The joints in hierarchy order (end sites excluded).
inline void BvhJoints(const BvhJoint& j, std::vector<const BvhJoint*>* out) {
  if (j.end_site) return;
  out->push_back(&j);
  for (const auto& c : j.children) BvhJoints(*c, out);
}

}  // namespace gaga::bvh

#endif  // GAGA_TESTS_CORE_BVH_READER_H_
