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

#include "tests/core/dog_limb.h"
#include "tests/core/dog_walk.h"

#include "tests/core/bvh_reader.h"
#include "tests/core/reference_math.h"

#include "core/gltf.h"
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

// ---- Fixture: the dog-like hindlimb of animate_test, walked by the pipeline,
// with a translation FDOF at the knee and small base rotations about y and z
// at the knee, ankle and pes so that
// every joint rotates about several axes (a planar limb would not tell a
// Zrotation Yrotation Xrotation file from one in any other order).
Limb WalkingHindlimb() {
  return DogLikeHindlimb([](Limb& limb) {
    limb.joints[1].base.r_deg = {0, 6, 4};
    // A translation-only FDOF: the BVH carries it in the position channels.
    limb.joints[1].fdofs.push_back({"knee_glide", {{}, {0, 1.5, -3}}, {}, {{}, {0, -1, 4}}});
    limb.joints[2].base.r_deg = {0, -5, 0};
    limb.joints[3].base.r_deg = {3, 0, -7};
  });
}

const Walk& TheWalk() {
  AnimateSpec animate;
  animate.frames_per_cycle = 60;
  static const Walk* w = WalkLimb(WalkingHindlimb(), animate).release();
  return *w;
}

// ---- The posed skeleton, BVH and glTF
using namespace refmath;  // tests/core/reference_math.h
using bvh::Bvh;
using bvh::BvhJoint;
using bvh::BvhParser;

// Every joint's world position in the posed skeleton is the animation's.
TEST(BipedPosedSkeleton, WorldPositionsAreTheAnimationsJointsAndFixedJointsKeepTheirOffset) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
  const PosedSkeleton s = BipedPosedSkeleton(w.limb, a);
  ASSERT_EQ(s.joints.size(), 1 + 2 * w.limb.joints.size());
  ASSERT_EQ(s.frames, a.frames);
  EXPECT_EQ(s.joints[0].name, "root");
  EXPECT_EQ(s.joints[1].name, "hip_r");
  EXPECT_EQ(s.joints.back().name, "pes_l");
  for (size_t j = 1; j < s.joints.size(); ++j) EXPECT_LT(s.joints[j].parent, static_cast<int>(j));
  // Only the knee (its glide FDOF) translates among the limb joints.
  for (size_t j = 1; j < s.joints.size(); ++j)
    EXPECT_EQ(s.joints[j].translates, s.joints[j].name.rfind("knee_", 0) == 0) << s.joints[j].name;
  double worst = 0, drift = 0;
  for (int f = 0; f < a.frames; ++f) {
    const std::vector<Transform> world = s.World(f);
    for (int k = 0; k < 3; ++k) worst = std::max(worst, std::fabs(world[0].p[k] - a.root_position_cm[3 * f + k]));
    for (int j = 0; j < a.joints; ++j) {
      for (int k = 0; k < 3; ++k) {
        const size_t o = (static_cast<size_t>(f) * a.joints + j) * 3 + k;
        worst = std::max({worst, std::fabs(world[1 + j].p[k] - a.right_joints_cm[o]),
                          std::fabs(world[1 + a.joints + j].p[k] - a.left_joints_cm[o])});
      }
    }
    for (size_t j = 1; j < s.joints.size(); ++j)
      if (!s.joints[j].translates) drift = std::max(drift, Norm(s.Local(f, static_cast<int>(j)).p - s.joints[j].rest_offset_cm));
  }
  EXPECT_LT(worst, 1e-9);
  EXPECT_LT(drift, 1e-9);
}

// The file re-parsed by an independent reader that poses it as Blender and
// Assimp do (position channels replace OFFSET).
TEST(AnimationBvh, ReparsedJointPositionsMatchTheAnimation) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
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
    std::map<std::string, Mat4> world;
    size_t col = 0;
    ASSERT_TRUE(bvh::PoseBvh(*bvh.root, Eye(), bvh.motion[f], &col, &world));
    ASSERT_EQ(col, bvh.motion[f].size());
    for (int k = 0; k < 3; ++k) worst = std::max(worst, std::fabs(world.at("root")[k][3] - a.root_position_cm[3 * f + k]));
    for (int j = 0; j < a.joints; ++j) {
      const std::string& name = w.limb.joints[j].name;
      const Mat4& pr = world.at(name + "_r");
      const Mat4& pl = world.at(name + "_l");
      for (int k = 0; k < 3; ++k) {
        const size_t o = (static_cast<size_t>(f) * a.joints + j) * 3 + k;
        worst = std::max({worst, std::fabs(pr[k][3] - a.right_joints_cm[o]), std::fabs(pl[k][3] - a.left_joints_cm[o])});
      }
    }
  }
  EXPECT_LT(worst, kBvhTolCm);
}

// Rotation-only channels where a joint does not translate: a non-root
// joint's position channels replace its OFFSET in Blender and Assimp, so only
// the root and the translating knee (knee_glide) carry them.
TEST(AnimationBvh, PositionChannelsOnlyOnTheRootAndTranslatingJoints) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  Bvh bvh;
  std::string error;
  ASSERT_TRUE(BvhParser(AnimationBvh(w.limb, w.anim.animation)).Parse(&bvh, &error)) << error;
  std::vector<const BvhJoint*> joints;
  bvh::BvhJoints(*bvh.root, &joints);
  ASSERT_EQ(joints.size(), 1 + 2 * w.limb.joints.size());
  const std::vector<std::string> six{"Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"};
  const std::vector<std::string> three{"Zrotation", "Yrotation", "Xrotation"};
  for (const BvhJoint* j : joints) {
    const bool translates = j == joints[0] || j->name.rfind("knee_", 0) == 0;
    EXPECT_EQ(j->channels, translates ? six : three) << j->name;
  }
}

// The rest pose (every channel zero) is the neutral standing limb: summed
// OFFSETs give each joint's neutral position relative to the root, computed
// here with the reference kinematics. Blender builds its bones from them.
TEST(AnimationBvh, RestPoseIsTheNeutralStance) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  Bvh bvh;
  std::string error;
  ASSERT_TRUE(BvhParser(AnimationBvh(w.limb, w.anim.animation)).Parse(&bvh, &error)) << error;
  for (int k = 0; k < 3; ++k) EXPECT_EQ(bvh.root->offset[k], 0.0);
  // The right chain at neutral: X_R = R(world_from_root), joints below it.
  Mat4 X = Rot(w.limb.world_from_root_r_deg);
  std::array<double, 3> rest{};
  const BvhJoint* j = bvh.root->children[0].get();
  for (const Joint& joint : w.limb.joints) {
    const std::vector<double> zero(joint.fdofs.size(), 0.0);
    X = Mul(X, RefJoint(joint, zero.data()));
    for (int k = 0; k < 3; ++k) rest[k] += j->offset[k];
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(rest[k], X[k][3], 2e-6) << joint.name << " axis " << k;
    j = j->children[0].get();
  }
  // The end site is a forward stub (a toe), not zero length.
  ASSERT_TRUE(j->end_site);
  EXPECT_GT(j->offset[2], 0.0);
}

// The .glb container: header, a JSON chunk and a BIN chunk, 4-byte aligned,
// with one node per joint and one LINEAR sampler per animated channel.
uint32_t U32(const std::string& s, size_t at) {
  uint32_t v = 0;
  for (int k = 3; k >= 0; --k) v = (v << 8) | static_cast<unsigned char>(s[at + k]);
  return v;
}

TEST(SkeletonGlb, BinaryContainerHoldsOneNodePerJointAndTheirChannels) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const PosedSkeleton s = BipedPosedSkeleton(w.limb, w.anim.animation);
  const std::string glb = SkeletonGlb(s, 1.5, "walker \"test\"");
  ASSERT_GE(glb.size(), 28u);
  EXPECT_EQ(glb.substr(0, 4), "glTF");
  EXPECT_EQ(U32(glb, 4), 2u);
  EXPECT_EQ(U32(glb, 8), glb.size());
  const uint32_t json_len = U32(glb, 12);
  EXPECT_EQ(json_len % 4, 0u);
  EXPECT_EQ(glb.substr(16, 4), "JSON");
  ASSERT_LE(20 + json_len + 8, glb.size());
  const std::string json = glb.substr(20, json_len);
  const size_t bin_at = 20 + json_len;
  const uint32_t bin_len = U32(glb, bin_at);
  EXPECT_EQ(bin_len % 4, 0u);
  EXPECT_EQ(glb.substr(bin_at + 4, 4), std::string("BIN\0", 4));
  EXPECT_EQ(bin_at + 8 + bin_len, glb.size());
  EXPECT_NE(json.find("\"buffers\":[{\"byteLength\":" + std::to_string(bin_len) + "}]"), std::string::npos);
  EXPECT_EQ(json.rfind("{\"asset\":{\"version\":\"2.0\"", 0), 0u);
  EXPECT_NE(json.find("\"name\":\"walker \\\"test\\\"\""), std::string::npos);  // escaped
  auto count = [&](const std::string& needle) {
    int n = 0;
    for (size_t at = json.find(needle); at != std::string::npos; at = json.find(needle, at + 1)) ++n;
    return n;
  };
  int translating = 0;
  for (const SkeletonJoint& j : s.joints) {
    translating += j.translates ? 1 : 0;
    EXPECT_EQ(count("{\"name\":\"" + j.name + "\","), 1) << j.name;  // its node
  }
  EXPECT_EQ(count("\"interpolation\":\"LINEAR\""), static_cast<int>(s.joints.size()) + translating);
  EXPECT_EQ(count("\"path\":\"rotation\""), static_cast<int>(s.joints.size()));
  EXPECT_EQ(count("\"path\":\"translation\""), translating);
  EXPECT_EQ(json.find("nan"), std::string::npos);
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

// RFC 4180 fields of one line (quoted fields may hold commas and "").
std::vector<std::string> SplitQuoted(const std::string& line) {
  std::vector<std::string> out(1);
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted && c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
      out.back() += '"';
      ++i;
    } else if (c == '"') {
      quoted = !quoted;
    } else if (c == ',' && !quoted) {
      out.emplace_back();
    } else {
      out.back() += c;
    }
  }
  return out;
}

// Distance from an end effector to the nearest copy of its print a whole
// number of strides along z (three strides either way suffice in one cycle).
double DistanceToPrints(const double* q, Vec3 print, double stride) {
  double d = 1e300;
  for (int k = -3; k <= 3; ++k) d = std::min(d, std::hypot(q[0] - print.x, q[1] - print.y, q[2] - print.z - k * stride));
  return d;
}

TEST(AnimationCsv, OneRowPerFrameWithTimeDegreesAndGeometricStance) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
  const double cycle = 1.25;
  const CsvExport csv = AnimationCsv(w.limb, a, cycle);
  ASSERT_FALSE(csv.data.empty());
  ASSERT_EQ(csv.data.back(), '\n');
  std::vector<std::string> lines = Split(csv.data.substr(0, csv.data.size() - 1), '\n');
  ASSERT_EQ(lines.size(), static_cast<size_t>(a.frames) + 1);
  const std::vector<std::string> header = Split(lines[0], ',');
  // frame, t, time_s, root x y z, pitch yaw roll, two stance flags; per side
  // each FDOF's value and its angle (or length); joint x y z per side.
  const size_t cols = 11 + 2 * 2 * static_cast<size_t>(a.fdofs) + 2 * 3 * static_cast<size_t>(a.joints);
  ASSERT_EQ(header.size(), cols);
  EXPECT_EQ(header[0], "frame");
  EXPECT_EQ(header[1], "t");
  EXPECT_EQ(header[2], "time_s");
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < header.size(); ++i) {
    EXPECT_TRUE(index.emplace(header[i], i).second) << "duplicate column " << header[i];
  }
  for (const char* name : {"hip_flex_r", "pes_flex_l", "knee_r_y_cm", "pes_l_z_cm", "root_z_cm", "pitch_deg"}) {
    EXPECT_TRUE(index.count(name)) << name;
  }
  // The angle sits beside its normalised value.
  ASSERT_TRUE(index.count("hip_flex_r_deg"));
  EXPECT_EQ(index.at("hip_flex_r_deg"), index.at("hip_flex_r") + 1);
  ASSERT_TRUE(index.count("knee_glide_l_cm"));  // a translation-only FDOF: a length
  const Fdof& hip_flex = w.limb.joints[0].fdofs[0];
  const Fdof& knee_glide = w.limb.joints[1].fdofs[1];
  const Vec3 rp = a.right_print.p, lp = a.left_print.p;
  const double S = a.timing.stride_cm;
  int stance_frames = 0;
  for (int f = 0; f < a.frames; ++f) {
    const std::vector<std::string> cells = Split(lines[f + 1], ',');
    ASSERT_EQ(cells.size(), cols) << "row " << f;
    std::vector<double> v;
    for (const std::string& c : cells) {
      char* end = nullptr;
      v.push_back(std::strtod(c.c_str(), &end));
      ASSERT_TRUE(!c.empty() && *end == '\0') << "row " << f << ": '" << c << "'";
    }
    const size_t o = static_cast<size_t>(f) * a.fdofs;
    EXPECT_EQ(v[0], f);
    EXPECT_NEAR(v[1], a.time[f], kCsv6Tol);
    EXPECT_NEAR(v[2], a.time[f] * cycle, kCsv6Tol);
    EXPECT_NEAR(v[index.at("root_z_cm")], a.root_position_cm[3 * f + 2], kCsv4Tol);
    EXPECT_NEAR(v[index.at("pitch_deg")], a.root_angles_rad[3 * f] * 180 / std::numbers::pi, kCsv4Tol);
    EXPECT_NEAR(v[index.at("knee_flex_l")], a.left_values[o + 2], kCsv6Tol);
    EXPECT_NEAR(v[index.at("knee_glide_r")], a.right_values[o + 3], kCsv6Tol);
    EXPECT_NEAR(v[index.at("pes_r_y_cm")], a.right_joints_cm[(static_cast<size_t>(f) * a.joints + 3) * 3 + 1], kCsv4Tol);
    // Degrees: the hip flexion's x rotation on the reference spline; the
    // glide's z translation (its largest component) in cm.
    EXPECT_NEAR(v[index.at("hip_flex_r_deg")],
                Spline({-1, 0, 1}, {hip_flex.min.r_deg[0], hip_flex.neutral.r_deg[0], hip_flex.max.r_deg[0]}, a.right_values[o]),
                kCsv4Tol);
    EXPECT_NEAR(v[index.at("knee_glide_l_cm")],
                Spline({-1, 0, 1}, {knee_glide.min.t_cm[2], knee_glide.neutral.t_cm[2], knee_glide.max.t_cm[2]},
                       a.left_values[o + 3]),
                kCsv4Tol);
    // Stance: the foot on its print, within the stated tolerance.
    const size_t ee = (static_cast<size_t>(f) * a.joints + a.joints - 1) * 3;
    const double dr = DistanceToPrints(&a.right_joints_cm[ee], rp, S), dl = DistanceToPrints(&a.left_joints_cm[ee], lp, S);
    EXPECT_EQ(v[index.at("right_stance")], dr <= kStanceToleranceCm ? 1 : 0) << "frame " << f << ": " << dr << " cm";
    EXPECT_EQ(v[index.at("left_stance")], dl <= kStanceToleranceCm ? 1 : 0) << "frame " << f << ": " << dl << " cm";
    stance_frames += static_cast<int>(v[index.at("right_stance")]);
  }
  // A walk: the right foot is down for part of the cycle, not all of it.
  EXPECT_GT(stance_frames, 0);
  EXPECT_LT(stance_frames, a.frames);
}

// The column dictionary: one row per data column, in order, with units, as
// plain CSV (quoted where a description has commas).
TEST(AnimationCsv, ColumnDictionaryNamesEveryColumnWithItsUnit) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const CsvExport csv = AnimationCsv(w.limb, w.anim.animation, 1.0);
  const std::vector<std::string> header = Split(csv.data.substr(0, csv.data.find('\n')), ',');
  std::vector<std::string> rows = Split(csv.columns.substr(0, csv.columns.size() - 1), '\n');
  ASSERT_EQ(rows.size(), header.size() + 1);
  EXPECT_EQ(rows[0], "column,unit,description");
  for (size_t i = 0; i < header.size(); ++i) {
    const std::vector<std::string> f = SplitQuoted(rows[i + 1]);
    ASSERT_EQ(f.size(), 3u) << rows[i + 1];
    EXPECT_EQ(f[0], header[i]);
    EXPECT_FALSE(f[2].empty()) << header[i];
    const std::string& name = header[i];
    if (name.size() > 3 && name.substr(name.size() - 3) == "_cm") {
      EXPECT_EQ(f[1], "cm") << name;
    }
    if (name.size() > 4 && name.substr(name.size() - 4) == "_deg") {
      EXPECT_EQ(f[1], "deg") << name;
    }
    if (name == "time_s") {
      EXPECT_EQ(f[1], "s");
    }
    if (name == "right_stance") {
      EXPECT_NE(f[2].find("within 1 cm"), std::string::npos) << f[2];
    }
  }
}


// ---- Skeleton track and animation.json
TEST(BipedSkeletonTrack, ChainsAreRootThenJointsAndStanceFeetStayOnTheirPrints) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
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
// Trackway geometry is closed-form double arithmetic.
constexpr double kTrackTol = 1e-9;

TEST(ComputeTrackway, PrintsRepeatEveryStrideAndTheGeometryFollows) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const GaitAnimation& a = w.anim.animation;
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
    const std::string svg = KeyPosesSvg(title, w.anim.animation);
    ExpectSvg(svg, {"<polyline", escaped});
    EXPECT_EQ(svg.find(title), std::string::npos);  // the raw title must be escaped
  }
  const Trackway tw = ComputeTrackway(w.anim.animation);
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

// A trace whose best fitness rises to `final_best` by `reached` and stays there.
ConvergenceTrace Trace(int iterations, int reached, double final_best) {
  ConvergenceTrace t;
  for (int i = 1; i <= iterations; ++i) {
    t.iteration.push_back(i);
    t.best.push_back(final_best * std::min(1.0, static_cast<double>(i) / reached));
    t.mean.push_back(0.5 * t.best.back());
  }
  return t;
}

TEST(Svg, ConvergenceTakesALogIterationAxisWhenTheBestComesEarly) {
  EXPECT_TRUE(ConvergenceLogAxisByDefault(Trace(10000, 20, 0.3)));
  EXPECT_TRUE(ConvergenceLogAxisByDefault(Trace(200, 20, 0.3)));
  EXPECT_FALSE(ConvergenceLogAxisByDefault(Trace(200, 150, 0.3)));  // still climbing late
  EXPECT_FALSE(ConvergenceLogAxisByDefault(Trace(50, 5, 0.3)));     // too short to need it
  const ConvergenceTrace early = Trace(1000, 20, 0.3);
  const std::string automatic = ConvergenceSvg("t", early);
  EXPECT_NE(automatic.find("iteration (logarithmic axis)"), std::string::npos);
  // Log ticks are the powers of ten; the fitness ticks are rounded (0.1 steps up to 0.3).
  for (const char* label : {">1<", ">10<", ">100<", ">1000<", ">0.1<", ">0.3<", "fitness, 1 / (1 + error)"})
    EXPECT_NE(automatic.find(label), std::string::npos) << label;
  const std::string linear = ConvergenceSvg("t", early, ConvergenceAxis::kLinear);
  EXPECT_EQ(linear.find("logarithmic"), std::string::npos);
  EXPECT_NE(linear.find(">200<"), std::string::npos);
  EXPECT_NE(ConvergenceSvg("t", Trace(200, 150, 0.3), ConvergenceAxis::kLog).find("logarithmic"), std::string::npos);
  ExpectSvg(automatic, {"class=\"axis x\"", "class=\"axis y\"", "class=\"legend\""});
}

TEST(Svg, PicturesHaveScaleBarsLegendsAndAxesWithUnits) {
  const Walk& w = TheWalk();
  ASSERT_TRUE(w.ok);
  const Trackway tw = ComputeTrackway(w.anim.animation);
  ExpectSvg(KeyPosesSvg("k", w.anim.animation), {"class=\"scale-bar\"", "class=\"legend\"", ">right limb<", ">left limb<"});
  ExpectSvg(TrackwaySvg("t", tw, false), {"class=\"scale-bar\"", "class=\"legend\"", "class=\"axis x\"",
                                          "forward, z (cm)", "lateral, x (cm)"});
  ExpectSvg(SpaceSvg("s", w.space, w.cs), {"class=\"axis x\"", "class=\"axis y\"", "(cm)", "class=\"scale-bar\""});
  const std::string quad = QuadTrackwaySvg("q", tw, tw);
  for (const char* limb : {"hind right", "hind left", "fore right", "fore left"}) EXPECT_NE(quad.find(limb), std::string::npos) << limb;
}

}  // namespace
}  // namespace gaga
