#include "core/export.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/core/reference_math.h"

#include "core/kinematics.h"
#include "core/pipeline.h"

namespace gaga {
namespace {

// The BVH prints 6 decimals: positions to 5e-7 cm, angles to 5e-7 deg
// (~1e-8 rad, ~1e-6 cm over a 1 m chain), four levels deep: well below 1e-3 cm.
constexpr double kBvhTolCm = 1e-3;
// The CSV prints positions and angles with 4 decimals, FDOF values with 6.
constexpr double kCsv4Tol = 5.1e-5;
constexpr double kCsv6Tol = 5.1e-7;
// Trackway geometry is closed-form double arithmetic.
constexpr double kTrackTol = 1e-9;

// ---- Fixture: the dog-like hindlimb of animate_test, walked by the pipeline,
// with a translation FDOF at the knee and small base rotations about y and z
// at the knee, ankle and pes so that
// every joint rotates about several axes (a planar limb would not tell a
// Zrotation Yrotation Xrotation file from one in any other order).
Limb WalkingHindlimb() {
  Limb limb;
  limb.root = "pelvis";
  Joint hip{"hip", {{0, 0, 0}, {-8, -9, -8}}, {}};
  hip.fdofs.push_back({"hip_flex", {{-25, 0, 0}, {}}, {{-12, 0, 0}, {}}, {{20, 0, 0}, {}}});
  hip.fdofs.push_back({"hip_abd", {{-12, -8, 0}, {}}, {{-12, 0, 0}, {}}, {{-12, 8, 0}, {}}});
  Joint knee{"knee", {{0, 6, 4}, {0, 0, 41}}, {}};
  knee.fdofs.push_back({"knee_flex", {{-20, 0, 0}, {}}, {}, {{20, 0, 0}, {}}});
  // A translation-only FDOF: the BVH carries it in the position channels.
  knee.fdofs.push_back({"knee_glide", {{}, {0, 1.5, -3}}, {}, {{}, {0, -1, 4}}});
  Joint ankle{"ankle", {{0, -5, 0}, {0, 0, 47}}, {}};
  ankle.fdofs.push_back({"ankle_flex", {{-20, 0, 0}, {}}, {}, {{15, 0, 0}, {}}});
  Joint pes{"pes", {{3, 0, -7}, {0, 0, 23}}, {}};
  pes.fdofs.push_back({"pes_flex", {{-20, 0, 0}, {}}, {}, {{20, 0, 0}, {}}});
  limb.joints = {hip, knee, ankle, pes};
  limb.default_step_length_hip_heights = 0.48;
  limb.world_from_root_r_deg = *SolveStandingOrientation(limb, {-1, 0, 0});
  return limb;
}

struct Walk {
  Limb limb;
  LimbSpace space;
  ConstrainedSpace cs;
  PathResult path;
  GaitAnimation anim;
  bool ok = false;
};

const Walk& TheWalk() {
  static const Walk* w = [] {
    auto* out = new Walk;
    out->limb = WalkingHindlimb();
    absl::Status st = RunExploreStage(out->limb, {5.0, 5.0}, 0, {}, &out->space);
    EXPECT_TRUE(st.ok()) << st;
    st = RunOrganizeStage(out->limb, out->space, {}, 0, {}, &out->cs);
    EXPECT_TRUE(st.ok()) << st;
    if (!st.ok()) return out;
    FindPathSpec find;
    find.ga.population = 200;
    find.ga.iterations = 200;
    find.ga.seed = 7;
    absl::StatusOr<PathResult> path = RunFindPathStage(out->space, out->cs, find, {});
    EXPECT_TRUE(path.ok()) << path.status();
    if (!path.ok()) return out;
    out->path = *path;
    AnimateSpec animate;
    animate.frames_per_cycle = 60;
    absl::StatusOr<AnimationResult> anim = RunAnimateStage(out->limb, out->space, out->cs, out->path, animate);
    EXPECT_TRUE(anim.ok()) << anim.status();
    if (!anim.ok()) return out;
    out->anim = anim->animation;
    out->ok = true;
    return out;
  }();
  return *w;
}

// ---- An independent BVH reader.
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
  bool ParseOffset(BvhJoint* j) {
    for (double& v : j->offset) v = std::stod(Next());
    return true;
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

using namespace refmath;  // tests/core/reference_math.h
Mat4 Translate(double x, double y, double z) { return Trans({x, y, z}); }

// Walks the hierarchy for one frame: local = Translate(OFFSET + position
// channels) * (rotations in the listed channel order); records world positions.
void Pose(const BvhJoint& j, const Mat4& parent, const std::vector<double>& row, size_t* col,
          std::map<std::string, std::array<double, 3>>* world) {
  double t[3] = {j.offset[0], j.offset[1], j.offset[2]};
  Mat4 R = Eye();
  for (const std::string& c : j.channels) {
    const double v = row[(*col)++];
    if (c == "Xposition") t[0] += v;
    else if (c == "Yposition") t[1] += v;
    else if (c == "Zposition") t[2] += v;
    else if (c == "Xrotation") R = Mul(R, RotAxis(0, v));
    else if (c == "Yrotation") R = Mul(R, RotAxis(1, v));
    else if (c == "Zrotation") R = Mul(R, RotAxis(2, v));
    else ADD_FAILURE() << "unknown channel " << c;
  }
  const Mat4 X = Mul(parent, Mul(Translate(t[0], t[1], t[2]), R));
  (*world)[j.name] = {X[0][3], X[1][3], X[2][3]};
  for (const auto& c : j.children) Pose(*c, X, row, col, world);
}

TEST(AnimationBvh, ReparsedJointPositionsMatchTheAnimation) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim;
  const std::string text = AnimationBvh(w.limb, a, 1.2);
  Bvh bvh;
  std::string error;
  ASSERT_TRUE(BvhParser(text).Parse(&bvh, &error)) << error;
  EXPECT_EQ(bvh.frames, a.frames);
  EXPECT_NEAR(bvh.frame_time, 1.2 / a.frames, 1e-6);
  ASSERT_EQ(bvh.motion.size(), static_cast<size_t>(a.frames));
  // The hierarchy: a root with one chain per side, each joint nested in the
  // previous one, ending in an End Site.
  ASSERT_EQ(bvh.root->children.size(), 2u);
  for (int side = 0; side < 2; ++side) {
    const BvhJoint* j = bvh.root->children[side].get();
    for (const Joint& limb_joint : w.limb.joints) {
      ASSERT_FALSE(j->end_site);
      EXPECT_EQ(j->name, limb_joint.name + (side == 0 ? "_r" : "_l"));
      ASSERT_EQ(j->children.size(), 1u);
      j = j->children[0].get();
    }
    EXPECT_TRUE(j->end_site);
  }
  double worst = 0;
  for (int f = 0; f < a.frames; ++f) {
    std::map<std::string, std::array<double, 3>> world;
    size_t col = 0;
    Pose(*bvh.root, Eye(), bvh.motion[f], &col, &world);
    ASSERT_EQ(col, bvh.motion[f].size());
    for (int k = 0; k < 3; ++k) worst = std::max(worst, std::fabs(world.at("root")[k] - a.root_position_cm[3 * f + k]));
    for (int j = 0; j < a.joints; ++j) {
      const std::string& name = w.limb.joints[j].name;
      const auto& pr = world.at(name + "_r");
      const auto& pl = world.at(name + "_l");
      for (int k = 0; k < 3; ++k) {
        const size_t o = (static_cast<size_t>(f) * a.joints + j) * 3 + k;
        worst = std::max({worst, std::fabs(pr[k] - a.right_joints_cm[o]), std::fabs(pl[k] - a.left_joints_cm[o])});
      }
    }
  }
  EXPECT_LT(worst, kBvhTolCm);
}

// ---- CSV
std::vector<std::string> Split(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == sep) {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

TEST(AnimationCsv, OneRowPerFrameWithTheHeaderColumns) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim;
  const std::string csv = AnimationCsv(w.limb, a);
  ASSERT_FALSE(csv.empty());
  ASSERT_EQ(csv.back(), '\n');
  std::vector<std::string> lines = Split(csv.substr(0, csv.size() - 1), '\n');
  ASSERT_EQ(lines.size(), static_cast<size_t>(a.frames) + 1);
  const std::vector<std::string> header = Split(lines[0], ',');
  // frame, t, root x y z, pitch yaw roll, two stance flags; FDOF values per
  // side; joint x y z per side.
  const size_t cols = 10 + 2 * static_cast<size_t>(a.fdofs) + 2 * 3 * static_cast<size_t>(a.joints);
  ASSERT_EQ(header.size(), cols);
  EXPECT_EQ(header[0], "frame");
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < header.size(); ++i) {
    EXPECT_TRUE(index.emplace(header[i], i).second) << "duplicate column " << header[i];
  }
  for (const char* name : {"hip_flex_r", "pes_flex_l", "knee_r_y_cm", "pes_l_z_cm", "root_z_cm", "pitch_deg"}) {
    EXPECT_TRUE(index.count(name)) << name;
  }
  for (int f = 0; f < a.frames; ++f) {
    const std::vector<std::string> cells = Split(lines[f + 1], ',');
    ASSERT_EQ(cells.size(), cols) << "row " << f;
    std::vector<double> v;
    for (const std::string& c : cells) {
      char* end = nullptr;
      v.push_back(std::strtod(c.c_str(), &end));
      ASSERT_TRUE(!c.empty() && *end == '\0') << "row " << f << ": '" << c << "'";
    }
    EXPECT_EQ(v[0], f);
    EXPECT_NEAR(v[1], a.time[f], kCsv6Tol);
    EXPECT_NEAR(v[index.at("root_z_cm")], a.root_position_cm[3 * f + 2], kCsv4Tol);
    EXPECT_NEAR(v[index.at("pitch_deg")], a.root_angles_rad[3 * f] * 180 / std::numbers::pi, kCsv4Tol);
    EXPECT_EQ(v[index.at("right_stance")], a.right_stance[f]);
    EXPECT_EQ(v[index.at("left_stance")], a.left_stance[f]);
    EXPECT_NEAR(v[index.at("knee_flex_l")], a.left_values[static_cast<size_t>(f) * a.fdofs + 2], kCsv6Tol);
    EXPECT_NEAR(v[index.at("knee_glide_r")], a.right_values[static_cast<size_t>(f) * a.fdofs + 3], kCsv6Tol);
    EXPECT_NEAR(v[index.at("pes_r_y_cm")], a.right_joints_cm[(static_cast<size_t>(f) * a.joints + 3) * 3 + 1], kCsv4Tol);
  }
}

// ---- Skeleton track and animation.json
TEST(BipedSkeletonTrack, ChainsAreRootThenJointsAndStanceFeetStayOnTheirPrints) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim;
  const SkeletonTrack t = BipedSkeletonTrack(w.limb, a, "hind");
  ASSERT_EQ(t.chains.size(), 2u);
  EXPECT_EQ(t.chains[0].name, "hind_right");
  EXPECT_EQ(t.chains[1].name, "hind_left");
  const size_t points = static_cast<size_t>(a.joints) + 1;
  for (int side = 0; side < 2; ++side) {
    const ChainTrack& c = t.chains[side];
    ASSERT_EQ(c.point_names.size(), points);
    EXPECT_EQ(c.point_names[0], "root");
    EXPECT_EQ(c.point_names.back(), w.limb.joints.back().name);
    ASSERT_EQ(c.positions_cm.size(), static_cast<size_t>(a.frames) * points * 3);
    const Vec3 print = side == 0 ? a.right_print.p : a.left_print.p;
    for (int f = 0; f < a.frames; ++f) {
      const double* p = &c.positions_cm[static_cast<size_t>(f) * points * 3];
      for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(p[k], a.root_position_cm[3 * f + k]);
      // The chain's end effector is the FK end effector of that side.
      const std::vector<double>& joints = side == 0 ? a.right_joints_cm : a.left_joints_cm;
      const size_t ee = (static_cast<size_t>(f) * a.joints + a.joints - 1) * 3;
      for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(p[(points - 1) * 3 + k], joints[ee + k]);
      // During stance the end effector sits on this cycle's print, within the
      // slip the animation reports (the print may repeat a stride away).
      if (c.stance[f]) {
        const Vec3 q{p[(points - 1) * 3], p[(points - 1) * 3 + 1], p[(points - 1) * 3 + 2]};
        double d = 1e300;
        for (int s = -1; s <= 1; ++s) d = std::min(d, Norm(q - (print + Vec3{0, 0, s * a.timing.stride_cm})));
        EXPECT_LE(d, a.max_stance_slip_cm + 1e-9) << "side " << side << " frame " << f;
      }
    }
  }
  ASSERT_EQ(t.prints.size(), 2u);
  EXPECT_EQ(t.events.front().name, "RD");
  const std::string json = AnimationJson("walker", "biped", 1.5, t);
  EXPECT_EQ(json.rfind("{\"format\":\"gaga-animation\",\"version\":1,\"model\":\"walker\"", 0), 0u);
  // Balanced brackets: one array per frame per chain plus the fixed ones.
  EXPECT_EQ(std::count(json.begin(), json.end(), '['), std::count(json.begin(), json.end(), ']'));
  EXPECT_EQ(std::count(json.begin(), json.end(), '{'), std::count(json.begin(), json.end(), '}'));
}

// ---- Trackway
TEST(ComputeTrackway, PrintsRepeatEveryStrideAndTheGeometryFollows) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim;
  const Trackway t = ComputeTrackway(a, 3);
  const double S = a.timing.stride_cm;
  ASSERT_EQ(t.right_prints_cm.size(), 3u);
  ASSERT_EQ(t.left_prints_cm.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(t.right_prints_cm[k].z, a.right_print.p.z + k * S, kTrackTol);
    EXPECT_NEAR(t.left_prints_cm[k].z, a.left_print.p.z + k * S, kTrackTol);
    EXPECT_NEAR(t.right_prints_cm[k].x, a.right_print.p.x, kTrackTol);
  }
  EXPECT_NEAR(t.stride_cm, S, kTrackTol);
  const Vec3 r0 = a.right_print.p, l0 = a.left_print.p, r1 = r0 + Vec3{0, 0, S};
  EXPECT_NEAR(t.gauge_cm, std::fabs(l0.x - r0.x), kTrackTol);
  EXPECT_NEAR(t.pace_cm, std::hypot(l0.x - r0.x, l0.y - r0.y, l0.z - r0.z), kTrackTol);
  // Pace angle at l0 between r0 and r1 (atan2 form, independent of acos).
  const Vec3 u = r0 - l0, v = r1 - l0;
  const double angle = std::atan2(Norm(Cross(u, v)), Dot(u, v)) * 180 / std::numbers::pi;
  EXPECT_NEAR(t.pace_angle_deg, angle, 1e-6);
}

// ---- SVG: well-formed enough (balanced tags under one <svg> element).
// Returns an empty string when well formed, else the problem.
std::string CheckXml(const std::string& s) {
  std::vector<std::string> stack;
  size_t i = 0;
  int roots = 0;
  while ((i = s.find('<', i)) != std::string::npos) {
    const size_t end = s.find('>', i);
    if (end == std::string::npos) return "unterminated tag at " + std::to_string(i);
    const std::string tag = s.substr(i + 1, end - i - 1);
    i = end + 1;
    if (tag.empty()) return "empty tag";
    if (tag[0] == '?' || tag[0] == '!') continue;
    if (tag[0] == '/') {
      const std::string name = tag.substr(1);
      if (stack.empty() || stack.back() != name) return "unbalanced </" + name + ">";
      stack.pop_back();
      continue;
    }
    const std::string name = tag.substr(0, tag.find_first_of(" \n\t/"));
    if (stack.empty()) ++roots;
    if (tag.back() != '/') stack.push_back(name);
    // Attribute quotes must pair up.
    if (std::count(tag.begin(), tag.end(), '"') % 2 != 0) return "odd quotes in <" + name + ">";
  }
  if (!stack.empty()) return "unclosed <" + stack.back() + ">";
  if (roots != 1) return "expected one root element, got " + std::to_string(roots);
  return "";
}

void ExpectSvg(const std::string& svg, const std::vector<std::string>& must_contain) {
  ASSERT_FALSE(svg.empty());
  EXPECT_EQ(svg.rfind("<svg", 0), 0u) << svg.substr(0, 40);
  const size_t last = svg.find_last_not_of(" \n");
  ASSERT_NE(last, std::string::npos);
  EXPECT_EQ(svg.substr(0, last + 1).substr(last + 1 - 6), "</svg>");
  EXPECT_EQ(CheckXml(svg), "");
  for (const std::string& m : must_contain) EXPECT_NE(svg.find(m), std::string::npos) << m;
  EXPECT_EQ(svg.find("nan"), std::string::npos);
  EXPECT_EQ(svg.find("inf"), std::string::npos);
}

TEST(Svg, ExportsAreWellFormed) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const std::string title = "dog <hind> & co";
  const std::string escaped = "dog &lt;hind&gt; &amp; co";
  {
    SCOPED_TRACE("key poses");
    const std::string svg = KeyPosesSvg(title, w.anim);
    ExpectSvg(svg, {"<polyline", escaped});
    EXPECT_EQ(svg.find(title), std::string::npos);  // the raw title must be escaped
  }
  const Trackway tw = ComputeTrackway(w.anim);
  {
    SCOPED_TRACE("trackway pes");
    ExpectSvg(TrackwaySvg(title, tw, false), {"<rect", escaped});
  }
  {
    SCOPED_TRACE("trackway manus");
    ExpectSvg(TrackwaySvg(title, tw, true), {"<ellipse", escaped});
  }
  {
    SCOPED_TRACE("convergence");
    const std::string svg = ConvergenceSvg(title, w.path.ga.trace);
    ExpectSvg(svg, {"<polyline", "<rect", escaped});
    ConvergenceTrace empty;
    ExpectSvg(ConvergenceSvg(title, empty), {escaped});
  }
  {
    SCOPED_TRACE("space");
    ExpectSvg(SpaceSvg(title, w.space, w.cs), {"<rect", escaped});
  }
}

}  // namespace
}  // namespace gaga
