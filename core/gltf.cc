#include "core/gltf.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace gaga {
namespace {

constexpr double kMetresPerCm = 0.01;
constexpr int kFloat = 5126, kUnsignedShort = 5123;
constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;

std::string Quote(const std::string& v) {
  std::string s = "\"";
  for (char c : v) {
    if (c == '"' || c == '\\') {
      s += '\\';
      s += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      absl::StrAppendFormat(&s, "\\u%04x", static_cast<unsigned char>(c));
    } else {
      s += c;
    }
  }
  return s + "\"";
}

void AppendU32(uint32_t v, std::string* out) {
  for (int k = 0; k < 4; ++k) out->push_back(static_cast<char>((v >> (8 * k)) & 0xff));
}

// The binary chunk and the bufferViews and accessors that point into it.
class BinBuilder {
 public:
  // A float accessor of `components` per element ("SCALAR", "VEC3", "VEC4");
  // min and max are written when `bounds` (glTF requires them on positions
  // and animation inputs).
  int Floats(const std::vector<float>& v, int components, const char* type, bool bounds, int target) {
    const int view = View(v.size() * 4, target);
    for (float x : v) AppendU32(std::bit_cast<uint32_t>(x), &bin_);
    std::string acc = absl::StrFormat(R"({"bufferView":%d,"componentType":%d,"count":%zu,"type":"%s")", view, kFloat,
                                      v.size() / components, type);
    if (bounds && !v.empty()) {
      std::vector<float> lo(v.begin(), v.begin() + components), hi = lo;
      for (size_t i = 0; i < v.size(); ++i) {
        lo[i % components] = std::min(lo[i % components], v[i]);
        hi[i % components] = std::max(hi[i % components], v[i]);
      }
      auto list = [](const std::vector<float>& x) {
        std::string s;
        for (size_t i = 0; i < x.size(); ++i) absl::StrAppendFormat(&s, "%s%.9g", i ? "," : "", x[i]);
        return s;
      };
      absl::StrAppend(&acc, ",\"min\":[", list(lo), "],\"max\":[", list(hi), "]");
    }
    accessors_.push_back(acc + "}");
    return static_cast<int>(accessors_.size()) - 1;
  }
  int Indices(const std::vector<uint16_t>& v) {
    const int view = View(v.size() * 2, kElementArrayBuffer);
    for (uint16_t x : v) {
      bin_.push_back(static_cast<char>(x & 0xff));
      bin_.push_back(static_cast<char>(x >> 8));
    }
    accessors_.push_back(absl::StrFormat(R"({"bufferView":%d,"componentType":%d,"count":%zu,"type":"SCALAR"})", view,
                                         kUnsignedShort, v.size()));
    return static_cast<int>(accessors_.size()) - 1;
  }
  std::string& bin() { return bin_; }
  const std::vector<std::string>& views() const { return views_; }
  const std::vector<std::string>& accessors() const { return accessors_; }

 private:
  int View(size_t bytes, int target) {
    while (bin_.size() % 4 != 0) bin_.push_back('\0');
    std::string view = absl::StrFormat(R"({"buffer":0,"byteOffset":%zu,"byteLength":%zu)", bin_.size(), bytes);
    if (target) absl::StrAppendFormat(&view, ",\"target\":%d", target);
    views_.push_back(view + "}");
    return static_cast<int>(views_.size()) - 1;
  }
  std::string bin_;
  std::vector<std::string> views_, accessors_;
};

// Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method).
std::array<double, 4> Quaternion(const Mat3& R) {
  const double tr = R(0, 0) + R(1, 1) + R(2, 2);
  std::array<double, 4> q;
  if (tr > 0) {
    const double s = 2 * std::sqrt(tr + 1);
    q = {(R(2, 1) - R(1, 2)) / s, (R(0, 2) - R(2, 0)) / s, (R(1, 0) - R(0, 1)) / s, s / 4};
  } else if (R(0, 0) > R(1, 1) && R(0, 0) > R(2, 2)) {
    const double s = 2 * std::sqrt(1 + R(0, 0) - R(1, 1) - R(2, 2));
    q = {s / 4, (R(0, 1) + R(1, 0)) / s, (R(0, 2) + R(2, 0)) / s, (R(2, 1) - R(1, 2)) / s};
  } else if (R(1, 1) > R(2, 2)) {
    const double s = 2 * std::sqrt(1 + R(1, 1) - R(0, 0) - R(2, 2));
    q = {(R(0, 1) + R(1, 0)) / s, s / 4, (R(1, 2) + R(2, 1)) / s, (R(0, 2) - R(2, 0)) / s};
  } else {
    const double s = 2 * std::sqrt(1 + R(2, 2) - R(0, 0) - R(1, 1));
    q = {(R(0, 2) + R(2, 0)) / s, (R(1, 2) + R(2, 1)) / s, s / 4, (R(1, 0) - R(0, 1)) / s};
  }
  const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  for (double& c : q) c /= n;
  return q;
}

// A spindle (two pyramids on a square ring a fifth of the way along) from the
// origin to `tip`, appended to a joint's mesh.
void AddSpindle(Vec3 tip, std::vector<float>* positions, std::vector<uint16_t>* indices) {
  const double length = Norm(tip);
  if (length < 1e-9) return;
  const Vec3 u = (1 / length) * tip;
  const Vec3 e = std::fabs(u.x) < 0.6 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
  Vec3 a = Cross(u, e);
  a = (1 / Norm(a)) * a;
  const Vec3 b = Cross(u, a);
  const double r = 0.08 * length;
  const auto base = static_cast<uint16_t>(positions->size() / 3);
  const Vec3 ring = 0.2 * tip;
  for (const Vec3& p : {Vec3{}, tip, ring + r * a, ring + r * b, ring - r * a, ring - r * b})
    for (int k = 0; k < 3; ++k) positions->push_back(static_cast<float>(p[k]));
  for (int i = 0; i < 4; ++i) {
    const auto p = static_cast<uint16_t>(base + 2 + i), n = static_cast<uint16_t>(base + 2 + (i + 1) % 4);
    indices->insert(indices->end(), {base, n, p, static_cast<uint16_t>(base + 1), p, n});
  }
}

std::string Vec(const std::array<double, 4>& v, int n) {
  std::string s = "[";
  for (int k = 0; k < n; ++k) absl::StrAppendFormat(&s, "%s%.9g", k ? "," : "", v[k]);
  return s + "]";
}

}  // namespace

std::string SkeletonGlb(const PosedSkeleton& s, double cycle_seconds, const std::string& name) {
  const int n = static_cast<int>(s.joints.size());
  std::vector<std::vector<int>> children(n);
  for (int j = 1; j < n; ++j) children[s.joints[j].parent].push_back(j);
  BinBuilder bin;
  // Meshes: one per joint, spindles to its children's rest positions (or its
  // end site).
  std::vector<std::string> meshes, nodes;
  std::vector<int> mesh_of(n, -1);
  for (int j = 0; j < n; ++j) {
    std::vector<float> positions;
    std::vector<uint16_t> indices;
    for (int c : children[j]) AddSpindle(kMetresPerCm * s.joints[c].rest_offset_cm, &positions, &indices);
    if (children[j].empty()) AddSpindle(kMetresPerCm * s.joints[j].end_site_cm, &positions, &indices);
    if (indices.empty()) continue;
    const int pos = bin.Floats(positions, 3, "VEC3", true, kArrayBuffer);
    const int idx = bin.Indices(indices);
    mesh_of[j] = static_cast<int>(meshes.size());
    meshes.push_back(absl::StrFormat(R"({"name":%s,"primitives":[{"attributes":{"POSITION":%d},"indices":%d,"material":0}]})",
                                     Quote(s.joints[j].name + "_bone"), pos, idx));
  }
  // The animation: keys, then per joint its rotations (sign-continuous, so
  // LINEAR slerp takes the short way) and translations.
  const int F = s.frames;
  std::vector<float> times(F);
  for (int f = 0; f < F; ++f) times[f] = static_cast<float>(f * cycle_seconds / F);
  const int input = bin.Floats(times, 1, "SCALAR", true, 0);
  std::vector<std::string> samplers, channels;
  for (int j = 0; j < n; ++j) {
    const bool moves = j == 0 || s.joints[j].translates;
    std::vector<float> rot, pos;
    std::array<double, 4> prev{0, 0, 0, 1};
    for (int f = 0; f < F; ++f) {
      const Transform& L = s.Local(f, j);
      std::array<double, 4> q = Quaternion(L.R);
      if (q[0] * prev[0] + q[1] * prev[1] + q[2] * prev[2] + q[3] * prev[3] < 0)
        for (double& c : q) c = -c;
      prev = q;
      for (double c : q) rot.push_back(static_cast<float>(c));
      if (moves)
        for (int k = 0; k < 3; ++k) pos.push_back(static_cast<float>(kMetresPerCm * L.p[k]));
    }
    for (const auto& [path, data, type, comps] :
         {std::tuple{"rotation", &rot, "VEC4", 4}, std::tuple{"translation", &pos, "VEC3", 3}}) {
      if (data->empty()) continue;
      const int out = bin.Floats(*data, comps, type, false, 0);
      channels.push_back(absl::StrFormat(R"({"sampler":%zu,"target":{"node":%d,"path":"%s"}})", samplers.size(), j, path));
      samplers.push_back(absl::StrFormat(R"({"input":%d,"interpolation":"LINEAR","output":%d})", input, out));
    }
    // The node: its first frame's pose, its children, its mesh.
    const Transform& L0 = s.Local(0, j);
    const std::array<double, 4> t0{kMetresPerCm * L0.p.x, kMetresPerCm * L0.p.y, kMetresPerCm * L0.p.z, 0};
    std::string node = absl::StrCat("{\"name\":", Quote(s.joints[j].name), ",\"translation\":", Vec(t0, 3),
                                    ",\"rotation\":", Vec(Quaternion(L0.R), 4));
    if (!children[j].empty()) absl::StrAppend(&node, ",\"children\":[", absl::StrJoin(children[j], ","), "]");
    if (mesh_of[j] >= 0) absl::StrAppend(&node, ",\"mesh\":", mesh_of[j]);
    nodes.push_back(node + "}");
  }
  while (bin.bin().size() % 4 != 0) bin.bin().push_back('\0');
  std::string json = absl::StrCat(
      R"({"asset":{"version":"2.0","generator":"GAGA gait-analysis server"},"scene":0,"scenes":[{"name":)", Quote(name),
      R"(,"nodes":[0],"extras":{"units":"metres","axes":"x lateral (+x the animal's left), y up, z forward"}}],)",
      "\"nodes\":[", absl::StrJoin(nodes, ","), "],\"meshes\":[", absl::StrJoin(meshes, ","), "],",
      R"("materials":[{"name":"bone","doubleSided":true,"pbrMetallicRoughness":{"baseColorFactor":[0.85,0.8,0.7,1],"metallicFactor":0,"roughnessFactor":0.8}}],)",
      R"("animations":[{"name":"walk","samplers":[)", absl::StrJoin(samplers, ","), "],\"channels\":[",
      absl::StrJoin(channels, ","), "]}],\"accessors\":[", absl::StrJoin(bin.accessors(), ","), "],\"bufferViews\":[",
      absl::StrJoin(bin.views(), ","), "],\"buffers\":[{\"byteLength\":", bin.bin().size(), "}]}");
  while (json.size() % 4 != 0) json += ' ';
  std::string glb;
  AppendU32(0x46546C67, &glb);  // "glTF"
  AppendU32(2, &glb);
  AppendU32(static_cast<uint32_t>(12 + 8 + json.size() + 8 + bin.bin().size()), &glb);
  AppendU32(static_cast<uint32_t>(json.size()), &glb);
  AppendU32(0x4E4F534A, &glb);  // "JSON"
  glb += json;
  AppendU32(static_cast<uint32_t>(bin.bin().size()), &glb);
  AppendU32(0x004E4942, &glb);  // "BIN\0"
  glb += bin.bin();
  return glb;
}

}  // namespace gaga
