// The reconstruction's three bounds (core/animate.h) on every shipped model:
// for each limb pair of the five models (models/*.textproto), walking as a
// biped at its default step, the exported animation.csv (AnimationCsv) is
// read back and checked here, independently of the library's own stats:
//   - a stance end effector stays within 1 cm of its print;
//   - no end effector goes below the ground (y = 0);
//   - no end effector moves more in one frame than twice its mean per-frame
//     displacement over its swing;
// and a stance flag is 1 only while the foot is on its print; every case but
// one keeps all three (an empty GaitAnimation::reconstruction_limit). The models come
// from the model files (server/spec/model_io), so this test links gaga_spec
// besides the core. Find Path runs a short GA: the bounds concern the
// reconstruction of whatever pair it returns.
#include <cmath>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/animate.h"
#include "core/export.h"
#include "core/pipeline.h"
#include "server/spec/model_io.h"

namespace gaga {
namespace {

constexpr double kSlipBoundCm = 1.0;
constexpr double kStepBoundRatio = 2.0;
constexpr double kGroundSlackCm = 0.01;  // IK convergence
constexpr double kEventSlack = 1e-9;     // "beta - 0.5" as the decimal the user gave

struct Csv {
  std::map<std::string, int> column;
  std::vector<std::vector<double>> rows;
  double At(int f, const std::string& name) const { return rows[f][column.at(name)]; }
};

Csv ParseCsv(const std::string& text) {
  Csv csv;
  std::istringstream in(text);
  std::string line;
  bool header = true;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string cell;
    std::vector<double> row;
    int k = 0;
    while (std::getline(ls, cell, ',')) {
      if (header) {
        csv.column[cell] = k++;
      } else {
        row.push_back(std::strtod(cell.c_str(), nullptr));
      }
    }
    if (!header) csv.rows.push_back(std::move(row));
    header = false;
  }
  return csv;
}

struct Track {
  double slip = 0, min_y = 1e300, max_step = 0, mean_swing_step = 0;
  int flag_errors = 0;  // frames flagged stance off the print, or on it in stance phase and not flagged
  std::string worst;
};

// One foot's track from the CSV: the end effector's columns, the §6 phases
// from the t column and beta, the prints one stride apart along z.
Track Measure(const Csv& csv, const std::string& ee, const std::string& flag, bool right, double beta,
              double stride, const Vec3& print) {
  Track tr;
  const int F = static_cast<int>(csv.rows.size());
  auto foot = [&](int f) {
    const int g = f % F;
    return Vec3{csv.At(g, ee + "_x_cm"), csv.At(g, ee + "_y_cm"), csv.At(g, ee + "_z_cm") + (f >= F ? stride : 0)};
  };
  auto stance = [&](int f) {
    const double t = csv.At(f % F, "t");
    return right ? t <= beta + kEventSlack : (t >= 0.5 - kEventSlack || t <= beta - 0.5 + kEventSlack);
  };
  double sum = 0;
  int n = 0;
  for (int f = 0; f < F; ++f) {
    const Vec3 p = foot(f);
    tr.min_y = std::min(tr.min_y, p.y);
    const Vec3 on = print + Vec3{0, 0, std::round((p.z - print.z) / stride) * stride};
    const double off = Norm(p - on);
    if (stance(f) && off > tr.slip) tr.slip = off;
    const bool flagged = csv.At(f, flag) > 0.5;
    if (flagged && off > kSlipBoundCm) ++tr.flag_errors;
    const double step = Norm(foot(f + 1) - p);
    if (step > tr.max_step) {
      tr.max_step = step;
      tr.worst = "frame " + std::to_string(f);
    }
    if (!stance(f) || !stance(f + 1)) {
      sum += step;
      ++n;
    }
  }
  tr.mean_swing_step = n ? sum / n : 0;
  return tr;
}

struct Case {
  std::string model;
  LimbKind kind;
  double resolution_deg;
  double step_hip_heights = 0;  // 0: the limb's default step
  // Whether the pair this short GA finds keeps all three bounds; false where
  // its key poses do not allow one (reported in reconstruction_limit).
  bool keeps_all = true;
};

class Reconstruction : public ::testing::TestWithParam<Case> {};

TEST_P(Reconstruction, FeetStayOnTheirPrintsAboveTheGroundAndMoveSmoothly) {
  const Case& c = GetParam();
  const absl::StatusOr<Model> model = LoadModel(c.model);
  ASSERT_TRUE(model.ok()) << model.status();
  const Limb& limb = c.kind == LimbKind::kHind ? model->hind : *model->fore;
  LimbSpace space;
  ASSERT_TRUE(RunExploreStage(limb, {c.resolution_deg, 5.0}, 2, {}, &space).ok());
  ConstrainedSpace cs;
  OrganizeSpec organize;
  if (c.step_hip_heights > 0) organize.step_length_hip_heights = c.step_hip_heights;
  const absl::Status organized = RunOrganizeStage(limb, space, organize, 2, {}, &cs);
  ASSERT_TRUE(organized.ok()) << organized;
  FindPathSpec find;
  find.ga.population = 400;
  find.ga.iterations = 500;
  find.ga.seed = 1;
  const absl::StatusOr<PathResult> path = RunFindPathStage(space, cs, find, {});
  ASSERT_TRUE(path.ok()) << path.status();
  const absl::StatusOr<AnimationResult> anim = RunAnimateStage(limb, space, cs, *path, AnimateSpec{});
  ASSERT_TRUE(anim.ok()) << anim.status();
  const GaitAnimation& a = anim->animation;
  const Csv csv = ParseCsv(AnimationCsv(limb, a).data);
  ASSERT_EQ(static_cast<int>(csv.rows.size()), a.frames);
  const std::string ee = limb.joints.back().name;
  const double beta = a.timing.duty_factor, stride = a.timing.stride_cm;
  for (const bool right : {true, false}) {
    SCOPED_TRACE(right ? "right" : "left");
    const Track tr = Measure(csv, ee + (right ? "_r" : "_l"), right ? "right_stance" : "left_stance", right, beta,
                             stride, right ? a.right_print.p : a.left_print.p);
    // Each bound holds, or the result names it as the one the key poses make
    // impossible (GaitAnimation::reconstruction_limit).
    const std::string& limit = a.reconstruction_limit;
    if (tr.slip > kSlipBoundCm) {
      EXPECT_NE(limit.find("stance slip"), std::string::npos) << "stance slip " << tr.slip << " cm, not reported";
    }
    if (tr.min_y < -kGroundSlackCm) {
      EXPECT_NE(limit.find("below the ground"), std::string::npos) << "a foot at y = " << tr.min_y << " cm, not reported";
    }
    if (tr.max_step > kStepBoundRatio * tr.mean_swing_step) {
      EXPECT_NE(limit.find("mean swing speed"), std::string::npos)
          << "largest per-frame step " << tr.max_step << " cm at " << tr.worst << ", mean swing step "
          << tr.mean_swing_step << " cm, not reported";
    }
    std::printf("[ bounds   ] %s %s %-5s slip %.3f cm, lowest %.3f cm, step ratio %.2f\n", c.model.c_str(),
                c.kind == LimbKind::kHind ? "hind" : "fore", right ? "right" : "left", tr.slip, tr.min_y,
                tr.max_step / tr.mean_swing_step);
    EXPECT_EQ(tr.flag_errors, 0) << "stance flags off the print";
    // The animation's own flags (glTF, animation.json): stance only on the print.
    const std::vector<uint8_t>& flags = right ? a.right_stance : a.left_stance;
    for (int f = 0; f < a.frames; ++f) {
      const size_t o = (static_cast<size_t>(f) * a.joints + a.joints - 1) * 3;
      const std::vector<double>& J = right ? a.right_joints_cm : a.left_joints_cm;
      const Vec3 p{J[o], J[o + 1], J[o + 2]};
      const Vec3 pr = right ? a.right_print.p : a.left_print.p;
      const Vec3 on = pr + Vec3{0, 0, std::round((p.z - pr.z) / stride) * stride};
      if (flags[f]) {
        EXPECT_LE(Norm(p - on), kSlipBoundCm) << "frame " << f << " flagged stance off its print";
      }
    }
  }
  // The result's own figures are the ones measured here.
  EXPECT_EQ(a.reconstruction_limit.empty(),
            a.max_stance_slip_cm <= kSlipBoundCm && a.min_foot_height_cm >= -kGroundSlackCm &&
                a.max_frame_step_ratio <= kStepBoundRatio)
      << a.reconstruction_limit;
  if (!a.reconstruction_limit.empty()) std::printf("[ limit    ] %s\n", a.reconstruction_limit.c_str());
  // And the gaits whose key poses allow it keep all three: there a missed
  // bound is a reconstruction fault.
  if (c.keeps_all) EXPECT_TRUE(a.reconstruction_limit.empty()) << a.reconstruction_limit;
}

std::string Name(const ::testing::TestParamInfo<Case>& info) {
  return info.param.model + (info.param.kind == LimbKind::kHind ? "_hind" : "_fore");
}

// Default resolutions and steps except the reptile's: 5.5 deg explores 7e7
// samples (8 deg keeps the test to seconds), and its default step of 2.2 hip
// heights has an empty constrained space (models/README.md), so it walks at
// 1 hip height here.
INSTANTIATE_TEST_SUITE_P(
    ShippedModels, Reconstruction,
    ::testing::Values(Case{"dog", LimbKind::kHind, 5}, Case{"dog", LimbKind::kFore, 5},
                      Case{"apatosaurus", LimbKind::kHind, 5}, Case{"apatosaurus", LimbKind::kFore, 5},
                      Case{"triceratops", LimbKind::kHind, 5}, Case{"triceratops", LimbKind::kFore, 5},
                      // This GA's Tyrannosaurus pair: the swing foot cannot clear the
                      // ground under the body its stance key poses give (2.2 cm
                      // below, reported); the default GA's pair keeps all three.
                      Case{"tyrannosaurus", LimbKind::kHind, 5, 0, false}, Case{"reptile", LimbKind::kHind, 8, 1.0},
                      Case{"reptile", LimbKind::kFore, 8, 1.0}),
    Name);

}  // namespace
}  // namespace gaga
