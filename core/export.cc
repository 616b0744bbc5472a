#include "core/export.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace gaga {
namespace {

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else if (c == '&') out += "&amp;";
    else out += c;
  }
  return out;
}

// A linear map of a data rectangle onto an SVG viewport (y up in data).
struct Frame2 {
  double x0, x1, y0, y1;  // data bounds
  double left, top, width, height;
  double X(double x) const { return left + (x - x0) / (x1 - x0) * width; }
  double Y(double y) const { return top + height - (y - y0) / (y1 - y0) * height; }
};

std::string SvgHeader(int w, int h, const std::string& title) {
  return absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" viewBox=\"0 0 %d %d\" "
      "font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n"
      "<text x=\"10\" y=\"18\" font-size=\"14\" font-weight=\"bold\">%s</text>\n",
      w, h, w, h, Escape(title));
}

// Colour scale of the dissertation's space figures.
const char* RmsColour(double deg) {
  if (deg < 15) return "#2ca02c";
  if (deg < 30) return "#9467bd";
  if (deg < 45) return "#e6c619";
  return "#d62728";
}

std::string Polyline(const std::vector<std::pair<double, double>>& pts, const char* stroke, const char* extra = "") {
  std::string s = "<polyline fill=\"none\" stroke=\"";
  absl::StrAppend(&s, stroke, "\" ", extra, " points=\"");
  for (const auto& [x, y] : pts) absl::StrAppendFormat(&s, "%.2f,%.2f ", x, y);
  absl::StrAppend(&s, "\"/>\n");
  return s;
}

std::vector<std::string> JointNames(const Limb& limb) {
  std::vector<std::string> names;
  for (const Joint& j : limb.joints) names.push_back(j.name);
  return names;
}

std::vector<std::string> FdofNames(const Limb& limb) {
  std::vector<std::string> names;
  for (const Joint& j : limb.joints)
    for (const Fdof& f : j.fdofs) names.push_back(f.name);
  return names;
}

}  // namespace

Trackway ComputeTrackway(const GaitAnimation& a, int strides) {
  Trackway t;
  const double S = a.timing.stride_cm;
  for (int k = 0; k < strides; ++k) {
    t.right_prints_cm.push_back(a.right_print.p + Vec3{0, 0, k * S});
    t.left_prints_cm.push_back(a.left_print.p + Vec3{0, 0, k * S});
  }
  t.stride_cm = S;
  const Vec3 r0 = t.right_prints_cm[0], l0 = t.left_prints_cm[0];
  const Vec3 r1 = strides > 1 ? t.right_prints_cm[1] : r0 + Vec3{0, 0, S};
  t.pace_cm = Norm(l0 - r0);
  t.gauge_cm = std::fabs(l0.x - r0.x);
  const Vec3 u = r0 - l0, v = r1 - l0;
  t.pace_angle_deg = std::acos(std::clamp(Dot(u, v) / (Norm(u) * Norm(v)), -1.0, 1.0)) * kRadToDeg;
  return t;
}

std::string AnimationCsv(const Limb& right, const GaitAnimation& a) {
  const std::vector<std::string> fdofs = FdofNames(right), joints = JointNames(right);
  std::string s = "frame,t,root_x_cm,root_y_cm,root_z_cm,pitch_deg,yaw_deg,roll_deg,right_stance,left_stance";
  for (const char* side : {"r", "l"})
    for (const auto& f : fdofs) absl::StrAppend(&s, ",", f, "_", side);
  for (const char* side : {"r", "l"})
    for (const auto& j : joints) absl::StrAppend(&s, ",", j, "_", side, "_x_cm,", j, "_", side, "_y_cm,", j, "_", side, "_z_cm");
  s += "\n";
  const int nf = a.fdofs, nj = a.joints;
  for (int f = 0; f < a.frames; ++f) {
    absl::StrAppendFormat(&s, "%d,%.6f", f, a.time[f]);
    for (int k = 0; k < 3; ++k) absl::StrAppendFormat(&s, ",%.4f", a.root_position_cm[3 * f + k]);
    for (int k = 0; k < 3; ++k) absl::StrAppendFormat(&s, ",%.4f", a.root_angles_rad[3 * f + k] * kRadToDeg);
    absl::StrAppendFormat(&s, ",%d,%d", a.right_stance[f], a.left_stance[f]);
    for (const auto* v : {&a.right_values, &a.left_values})
      for (int k = 0; k < nf; ++k) absl::StrAppendFormat(&s, ",%.6f", (*v)[static_cast<size_t>(f) * nf + k]);
    for (const auto* p : {&a.right_joints_cm, &a.left_joints_cm})
      for (int k = 0; k < nj * 3; ++k) absl::StrAppendFormat(&s, ",%.4f", (*p)[static_cast<size_t>(f) * nj * 3 + k]);
    s += "\n";
  }
  return s;
}

SkeletonTrack BipedSkeletonTrack(const Limb& right, const GaitAnimation& a, const std::string& prefix) {
  SkeletonTrack t;
  t.frames = a.frames;
  t.time = a.time;
  const std::string pre = prefix.empty() ? "" : prefix + "_";
  const int nj = a.joints;
  const std::vector<std::string> joints = JointNames(right);
  for (int side = 0; side < 2; ++side) {
    ChainTrack c;
    c.name = pre + (side == 0 ? "right" : "left");
    c.kind = "limb";
    c.point_names.push_back("root");
    c.point_names.insert(c.point_names.end(), joints.begin(), joints.end());
    const std::vector<double>& joints_cm = side == 0 ? a.right_joints_cm : a.left_joints_cm;
    c.positions_cm.reserve(static_cast<size_t>(a.frames) * (nj + 1) * 3);
    // Root position (shared by both limbs), then the joints.
    for (int f = 0; f < a.frames; ++f) {
      for (int k = 0; k < 3; ++k) c.positions_cm.push_back(a.root_position_cm[3 * f + k]);
      const size_t off = static_cast<size_t>(f) * nj * 3;
      c.positions_cm.insert(c.positions_cm.end(), joints_cm.begin() + off, joints_cm.begin() + off + nj * 3);
    }
    c.stance = side == 0 ? a.right_stance : a.left_stance;
    t.chains.push_back(std::move(c));
  }
  const GaitEvents& e = a.events;
  const std::string r = pre + "right", l = pre + "left";
  t.events = {{"RD", r, e.rd}, {"RLU", r, e.rlu}, {"RLD", r, e.rld}, {"RU", r, e.ru}, {"LD", l, e.ld}, {"LU", l, e.lu}};
  t.prints = {{r, a.right_print.p, e.rd}, {l, a.left_print.p, e.ld}};
  return t;
}

std::string AnimationJson(const std::string& model, const std::string& kind, double cycle_seconds,
                          const SkeletonTrack& t) {
  auto quoted = [](const std::string& v) {
    std::string s = "\"";
    for (char c : v) {
      if (c == '"' || c == '\\') s += '\\';
      s += c;
    }
    return s + "\"";
  };
  std::string s = absl::StrFormat(
      "{\"format\":\"gaga-animation\",\"version\":1,\"model\":%s,\"kind\":%s,"
      "\"units\":{\"length\":\"cm\",\"time\":\"stride fraction\"},"
      "\"axes\":{\"lateral\":\"x\",\"up\":\"y\",\"forward\":\"z\"},\"cycle_seconds\":%.6g,\"frames\":%d,\"time\":[",
      quoted(model), quoted(kind), cycle_seconds, t.frames);
  for (size_t f = 0; f < t.time.size(); ++f) absl::StrAppendFormat(&s, "%s%.6g", f ? "," : "", t.time[f]);
  s += "],\"chains\":[";
  for (size_t c = 0; c < t.chains.size(); ++c) {
    const ChainTrack& ch = t.chains[c];
    absl::StrAppend(&s, c ? "," : "", "{\"name\":", quoted(ch.name), ",\"kind\":", quoted(ch.kind), ",\"points\":[");
    for (size_t k = 0; k < ch.point_names.size(); ++k) absl::StrAppend(&s, k ? "," : "", quoted(ch.point_names[k]));
    // One array per frame of points x 3 numbers.
    s += "],\"positions_cm\":[";
    const size_t per_frame = ch.point_names.size() * 3;
    for (int f = 0; f < t.frames; ++f) {
      s += f ? ",[" : "[";
      for (size_t k = 0; k < per_frame; ++k)
        absl::StrAppendFormat(&s, "%s%.3f", k ? "," : "", ch.positions_cm[f * per_frame + k]);
      s += "]";
    }
    s += "],\"stance\":[";
    for (size_t f = 0; f < ch.stance.size(); ++f) absl::StrAppend(&s, f ? "," : "", ch.stance[f] ? 1 : 0);
    s += "]}";
  }
  s += "],\"events\":[";
  for (size_t k = 0; k < t.events.size(); ++k)
    absl::StrAppendFormat(&s, "%s{\"name\":%s,\"chain\":%s,\"time\":%.6g}", k ? "," : "", quoted(t.events[k].name),
                          quoted(t.events[k].chain), t.events[k].time);
  s += "],\"prints\":[";
  for (size_t k = 0; k < t.prints.size(); ++k) {
    const TrackPrint& p = t.prints[k];
    absl::StrAppendFormat(&s, "%s{\"chain\":%s,\"position_cm\":[%.3f,%.3f,%.3f],\"time\":%.6g}", k ? "," : "",
                          quoted(p.chain), p.position_cm.x, p.position_cm.y, p.position_cm.z, p.time);
  }
  s += "]}\n";
  return s;
}

namespace {

// BVH pieces shared by the bipedal and quadrupedal files: a limb chain's
// hierarchy below a body frame, and its channels for one frame.
void BvhChain(const Limb& limb, const std::string& suffix, const Mat3& R_Broot, std::string indent, std::string* s) {
  bool first = true;
  for (const Joint& j : limb.joints) {
    absl::StrAppendFormat(s, "%sJOINT %s_%s\n%s{\n", indent, j.name, suffix, indent);
    indent += "  ";
    // The first joint hangs from the body frame through the limb root's
    // fixed orientation R_Broot.
    const Vec3 off = (first ? R_Broot : Mat3::Identity()) * Vec3{j.base.t_cm[0], j.base.t_cm[1], j.base.t_cm[2]};
    first = false;
    absl::StrAppendFormat(s, "%sOFFSET %.6f %.6f %.6f\n", indent, off.x, off.y, off.z);
    absl::StrAppendFormat(s, "%sCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n", indent);
  }
  absl::StrAppendFormat(s, "%sEnd Site\n%s{\n%s  OFFSET 0 0 0\n%s}\n", indent, indent, indent, indent);
  for (size_t k = 0; k < limb.joints.size(); ++k) {
    indent.resize(indent.size() - 2);
    absl::StrAppendFormat(s, "%s}\n", indent);
  }
}

void BvhChainMotion(const Limb& limb, const double* values, const Mat3& R_Broot, std::string* s) {
  bool first = true;
  for (const Joint& j : limb.joints) {
    const Pose6 c = RomConfiguration(j, std::span<const double>(values, j.fdofs.size()));
    values += j.fdofs.size();
    // Local = Tr(base.t) R(base.r) Tr(rom.t) R(rom.r) = Tr(base.t + Rb rom.t) (Rb Rr).
    Transform Rb = PoseTransform({j.base.r_deg, {0, 0, 0}});
    if (first) Rb.R = R_Broot * Rb.R;
    first = false;
    const Transform Rr = PoseTransform({c.r_deg, {0, 0, 0}});
    const Vec3 dp = Rb.R * Vec3{c.t_cm[0], c.t_cm[1], c.t_cm[2]};
    const Vec3 e = EulerFromRotation(Rb.R * Rr.R);
    absl::StrAppendFormat(s, " %.6f %.6f %.6f %.6f %.6f %.6f", dp.x, dp.y, dp.z, e.z * kRadToDeg, e.y * kRadToDeg,
                          e.x * kRadToDeg);
  }
}

void BvhPose(const Transform& X, std::string* s) {
  const Vec3 e = EulerFromRotation(X.R);
  absl::StrAppendFormat(s, "%.6f %.6f %.6f %.6f %.6f %.6f", X.p.x, X.p.y, X.p.z, e.z * kRadToDeg, e.y * kRadToDeg,
                        e.x * kRadToDeg);
}

const Mat3 kMirrorX{{-1, 0, 0, 0, 1, 0, 0, 0, 1}};

}  // namespace

std::string AnimationBvh(const Limb& right, const GaitAnimation& a, double cycle_seconds) {
  const Limb left = MirrorLimb(right);
  std::string s = "HIERARCHY\nROOT root\n{\n  OFFSET 0 0 0\n"
                  "  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n";
  const Mat3 R_BR = a.R_B_right_root, R_BL = kMirrorX * a.R_B_right_root * kMirrorX;
  BvhChain(right, "r", R_BR, "  ", &s);
  BvhChain(left, "l", R_BL, "  ", &s);
  s += "}\nMOTION\n";
  absl::StrAppendFormat(&s, "Frames: %d\nFrame Time: %.6f\n", a.frames, cycle_seconds / a.frames);
  const size_t nf = a.fdofs;
  for (int f = 0; f < a.frames; ++f) {
    BvhPose(a.root_pose[f], &s);
    BvhChainMotion(right, a.right_values.data() + f * nf, R_BR, &s);
    BvhChainMotion(left, a.left_values.data() + f * nf, R_BL, &s);
    s += "\n";
  }
  return s;
}

std::string QuadAnimationBvh(const Limb& hind_right, const Limb& fore_right, const QuadAnimationFrames& q,
                             double cycle_seconds) {
  const Limb hind_left = MirrorLimb(hind_right), fore_left = MirrorLimb(fore_right);
  const GaitAnimation& h = *q.hind;
  const GaitAnimation& fa = *q.fore;
  std::string s = "HIERARCHY\nROOT hind_root\n{\n  OFFSET 0 0 0\n"
                  "  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n";
  const Mat3 R_HR = h.R_B_right_root, R_HL = kMirrorX * h.R_B_right_root * kMirrorX;
  const Mat3 R_FR = fa.R_B_right_root, R_FL = kMirrorX * fa.R_B_right_root * kMirrorX;
  BvhChain(hind_right, "hr", R_HR, "  ", &s);
  BvhChain(hind_left, "hl", R_HL, "  ", &s);
  // The fore body frame hangs from the hind one with its own 6 channels (the
  // trunk is not rigid).
  s += "  JOINT fore_root\n  {\n    OFFSET 0 0 0\n"
       "    CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n";
  BvhChain(fore_right, "fr", R_FR, "    ", &s);
  BvhChain(fore_left, "fl", R_FL, "    ", &s);
  s += "  }\n}\nMOTION\n";
  absl::StrAppendFormat(&s, "Frames: %d\nFrame Time: %.6f\n", h.frames, cycle_seconds / h.frames);
  const size_t nh = h.fdofs, nfo = fa.fdofs;
  for (int w = 0; w < h.frames; ++w) {
    const int g = q.fore_frame[w];
    BvhPose(h.root_pose[w], &s);
    BvhChainMotion(hind_right, h.right_values.data() + w * nh, R_HR, &s);
    BvhChainMotion(hind_left, h.left_values.data() + w * nh, R_HL, &s);
    s += " ";
    BvhPose(h.root_pose[w].Inverse() * q.X_WF[w], &s);
    BvhChainMotion(fore_right, fa.right_values.data() + g * nfo, R_FR, &s);
    BvhChainMotion(fore_left, fa.left_values.data() + g * nfo, R_FL, &s);
    s += "\n";
  }
  return s;
}

std::string KeyPosesSvg(const std::string& title, const GaitAnimation& a) {
  const char* names[5] = {"RD", "RLU", "RLD", "RU", "mid-swing"};
  const int W = 1000, H = 320, panel = W / 5;
  // Common scale over all frames (z relative to the root, y absolute).
  double zmin = 1e300, zmax = -1e300, ymax = 0;
  for (int f = 0; f < a.frames; ++f) {
    const double rz = a.root_position_cm[3 * f + 2];
    for (const auto* p : {&a.right_joints_cm, &a.left_joints_cm}) {
      for (int j = 0; j < a.joints; ++j) {
        const double z = (*p)[(static_cast<size_t>(f) * a.joints + j) * 3 + 2] - rz;
        zmin = std::min(zmin, z);
        zmax = std::max(zmax, z);
        ymax = std::max(ymax, (*p)[(static_cast<size_t>(f) * a.joints + j) * 3 + 1]);
      }
    }
    ymax = std::max(ymax, a.root_position_cm[3 * f + 1]);
  }
  const double span = std::max({zmax - zmin, ymax, 1.0}) * 1.15;
  std::string s = SvgHeader(W, H, title);
  for (int k = 0; k < 5; ++k) {
    const int f = std::clamp(static_cast<int>(std::lround(a.key_times[k] * a.frames)) % a.frames, 0, a.frames - 1);
    const double rz = a.root_position_cm[3 * f + 2];
    const Frame2 fr{-span / 2, span / 2, 0, span, static_cast<double>(k * panel + 10), 40.0, panel - 20.0, H - 70.0};
    absl::StrAppendFormat(&s, "<g><title>%s</title>\n<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#8b6d4c\" stroke-width=\"2\"/>\n",
                          names[k], fr.X(-span / 2), fr.Y(0), fr.X(span / 2), fr.Y(0));
    for (const auto& [pts, colour, dash] :
         {std::tuple{&a.left_joints_cm, "#1f77b4", "stroke-dasharray=\"5,3\" stroke-width=\"2\""},
          std::tuple{&a.right_joints_cm, "#d62728", "stroke-width=\"3\""}}) {
      std::vector<std::pair<double, double>> line{{fr.X(0), fr.Y(a.root_position_cm[3 * f + 1])}};
      for (int j = 0; j < a.joints; ++j) {
        const size_t o = (static_cast<size_t>(f) * a.joints + j) * 3;
        line.push_back({fr.X((*pts)[o + 2] - rz), fr.Y((*pts)[o + 1])});
      }
      s += Polyline(line, colour, dash);
    }
    absl::StrAppendFormat(&s, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"4\" fill=\"black\"/>\n", fr.X(0),
                          fr.Y(a.root_position_cm[3 * f + 1]));
    absl::StrAppendFormat(&s, "<text x=\"%d\" y=\"%d\" text-anchor=\"middle\">%s (t = %.2f)</text></g>\n",
                          k * panel + panel / 2, H - 12, names[k], a.key_times[k]);
  }
  s += "<text x=\"990\" y=\"18\" text-anchor=\"end\" fill=\"#555\">side view, travel to the right; red right limb, blue dashed left</text>\n</svg>\n";
  return s;
}

std::string TrackwaySvg(const std::string& title, const Trackway& t, bool manus) {
  const int W = 1000, H = 360;
  double zmin = 1e300, zmax = -1e300, xmax = 1;
  for (const auto* v : {&t.right_prints_cm, &t.left_prints_cm}) {
    for (const Vec3& p : *v) {
      zmin = std::min(zmin, p.z);
      zmax = std::max(zmax, p.z);
      xmax = std::max(xmax, std::fabs(p.x));
    }
  }
  const double pad = 0.15 * (zmax - zmin + 1);
  const double half = std::max(xmax * 1.6, (zmax - zmin + 2 * pad) * (H - 120.0) / (W - 40.0) / 2);
  const Frame2 fr{zmin - pad, zmax + pad, -half, half, 20, 40, W - 40.0, H - 120.0};
  std::string s = SvgHeader(W, H, title);
  absl::StrAppendFormat(&s, "<line x1=\"20\" y1=\"%.1f\" x2=\"%d\" y2=\"%.1f\" stroke=\"#bbb\" stroke-dasharray=\"4,4\"/>\n",
                        fr.Y(0), W - 20, fr.Y(0));
  const double r = std::max(4.0, 0.04 * (fr.X(zmax) - fr.X(zmin)) / static_cast<double>(std::max<size_t>(1, t.right_prints_cm.size())));
  for (const auto& [v, colour, label] : {std::tuple{&t.right_prints_cm, "#d62728", "R"}, std::tuple{&t.left_prints_cm, "#1f77b4", "L"}}) {
    for (size_t i = 0; i < v->size(); ++i) {
      // Top view: forward z to the right, the animal's left (+x) up.
      const double cx = fr.X((*v)[i].z), cy = fr.Y((*v)[i].x);
      if (manus) {
        absl::StrAppendFormat(&s, "<ellipse cx=\"%.1f\" cy=\"%.1f\" rx=\"%.1f\" ry=\"%.1f\" fill=\"%s\"/>\n", cx, cy, r, r * 0.7, colour);
      } else {
        absl::StrAppendFormat(&s, "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"%s\"/>\n", cx - r, cy - r * 0.7, 2 * r, 1.4 * r, colour);
      }
      absl::StrAppendFormat(&s, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\" fill=\"white\" font-size=\"10\">%s%zu</text>\n", cx, cy + 4, label, i);
    }
  }
  absl::StrAppendFormat(&s, "<text x=\"20\" y=\"%d\">stride %.1f cm   pace %.1f cm   gauge %.1f cm   pace angle %.1f deg</text>\n",
                        H - 40, t.stride_cm, t.pace_cm, t.gauge_cm, t.pace_angle_deg);
  s += absl::StrFormat("<text x=\"20\" y=\"%d\" fill=\"#555\">top view, travel to the right; red right %s, blue left</text>\n</svg>\n",
                       H - 20, manus ? "manus" : "pes");
  return s;
}

std::string ConvergenceSvg(const std::string& title, const ConvergenceTrace& tr) {
  const int W = 800, H = 400;
  std::string s = SvgHeader(W, H, title);
  if (tr.iteration.empty()) return s + "</svg>\n";
  double ymax = 0;
  for (double v : tr.best) ymax = std::max(ymax, v);
  ymax = ymax > 0 ? ymax * 1.05 : 1.0;
  const Frame2 fr{0, static_cast<double>(tr.iteration.back()), 0, ymax, 70, 40, W - 100.0, H - 100.0};
  absl::StrAppendFormat(&s, "<rect x=\"70\" y=\"40\" width=\"%d\" height=\"%d\" fill=\"none\" stroke=\"#888\"/>\n", W - 100, H - 100);
  for (int k = 0; k <= 4; ++k) {
    const double y = ymax * k / 4;
    absl::StrAppendFormat(&s, "<text x=\"64\" y=\"%.1f\" text-anchor=\"end\" font-size=\"10\">%.3g</text>\n", fr.Y(y) + 3, y);
    const double x = fr.x1 * k / 4;
    absl::StrAppendFormat(&s, "<text x=\"%.1f\" y=\"%d\" text-anchor=\"middle\" font-size=\"10\">%.0f</text>\n", fr.X(x), H - 45, x);
  }
  std::vector<std::pair<double, double>> best, mean;
  for (size_t i = 0; i < tr.iteration.size(); ++i) {
    best.push_back({fr.X(tr.iteration[i]), fr.Y(tr.best[i])});
    mean.push_back({fr.X(tr.iteration[i]), fr.Y(tr.mean[i])});
  }
  s += Polyline(mean, "#1f77b4", "stroke-width=\"1.5\"");
  s += Polyline(best, "#d62728", "stroke-width=\"2\"");
  absl::StrAppendFormat(&s, "<text x=\"%d\" y=\"%d\" text-anchor=\"middle\">iteration</text>\n", W / 2, H - 25);
  s += "<text x=\"80\" y=\"58\" fill=\"#d62728\">best fitness</text><text x=\"80\" y=\"74\" fill=\"#1f77b4\">population mean</text>\n</svg>\n";
  return s;
}

std::string SpaceSvg(const std::string& title, const LimbSpace& space, const ConstrainedSpace& cs) {
  const BoxGrid& g = cs.grid;
  const int W = 900;
  const double cell = std::min(16.0, 820.0 / g.nz);
  const int H = static_cast<int>(g.ny * cell) + 110;
  std::string s = SvgHeader(W, H, title);
  const double x0 = 40, y0 = 40;
  // Explored boxes (projected over x): light grey.
  std::vector<uint8_t> explored(static_cast<size_t>(g.ny) * g.nz, 0);
  for (int iz = 0; iz < g.nz; ++iz)
    for (int iy = 0; iy < g.ny; ++iy)
      for (int ix = 0; ix < g.nx; ++ix)
        if (!std::isnan(cs.box_min_rms_rad[g.Index(ix, iy, iz)])) explored[iy * g.nz + iz] = 1;
  // Constrained samples: min RMS orientation change per projected cell.
  std::vector<double> best(static_cast<size_t>(g.ny) * g.nz, std::numeric_limits<double>::infinity());
  for (const uint32_t sm : cs.samples) {
    const float* a = &space.angles_rad[3 * static_cast<size_t>(sm)];
    const float* p = &space.positions_cm[3 * static_cast<size_t>(sm)];
    const int iy = g.Coord(1, p[1]), iz = g.Coord(2, p[2]);
    const double rms = std::sqrt((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) / 3.0) * kRadToDeg;
    best[iy * g.nz + iz] = std::min(best[iy * g.nz + iz], rms);
  }
  for (int iz = 0; iz < g.nz; ++iz) {
    for (int iy = 0; iy < g.ny; ++iy) {
      const double x = x0 + iz * cell, y = y0 + (g.ny - 1 - iy) * cell;
      const double b = best[iy * g.nz + iz];
      if (std::isfinite(b)) {
        absl::StrAppendFormat(&s, "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"%s\"/>\n", x, y, cell, cell, RmsColour(b));
      } else if (explored[iy * g.nz + iz]) {
        absl::StrAppendFormat(&s, "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"#e5e5e5\"/>\n", x, y, cell, cell);
      }
    }
  }
  absl::StrAppendFormat(&s,
                        "<text x=\"40\" y=\"%d\">side projection (z forward, y up), box %.1f cm: grey explored, coloured "
                        "constrained (%lld of %lld samples)</text>\n",
                        H - 45, g.box_cm, static_cast<long long>(cs.samples.size()), static_cast<long long>(cs.explored_count));
  const char* labels[4] = {"&lt; 15 deg", "15-30", "30-45", "&gt; 45"};
  const double mids[4] = {5, 20, 35, 50};
  for (int k = 0; k < 4; ++k) {
    absl::StrAppendFormat(&s, "<rect x=\"%d\" y=\"%d\" width=\"12\" height=\"12\" fill=\"%s\"/><text x=\"%d\" y=\"%d\">%s</text>\n",
                          40 + k * 110, H - 30, RmsColour(mids[k]), 56 + k * 110, H - 20, labels[k]);
  }
  return s + "</svg>\n";
}

std::string SkeletonTrackCsv(const SkeletonTrack& t) {
  std::string s = "frame,t";
  for (const ChainTrack& c : t.chains)
    for (const std::string& p : c.point_names)
      absl::StrAppend(&s, ",", c.name, "_", p, "_x_cm,", c.name, "_", p, "_y_cm,", c.name, "_", p, "_z_cm");
  for (const ChainTrack& c : t.chains)
    if (!c.stance.empty()) absl::StrAppend(&s, ",", c.name, "_stance");
  s += "\n";
  for (int f = 0; f < t.frames; ++f) {
    absl::StrAppendFormat(&s, "%d,%.6f", f, t.time[f]);
    for (const ChainTrack& c : t.chains) {
      const size_t n = c.point_names.size() * 3;
      for (size_t k = 0; k < n; ++k) absl::StrAppendFormat(&s, ",%.4f", c.positions_cm[f * n + k]);
    }
    for (const ChainTrack& c : t.chains)
      if (!c.stance.empty()) absl::StrAppend(&s, ",", c.stance[f] ? 1 : 0);
    s += "\n";
  }
  return s;
}

std::string SkeletonKeyPosesSvg(const std::string& title, const SkeletonTrack& t) {
  const int W = 1000, H = 560, panels = 4, panel = W / panels;
  const size_t n_events = std::min<size_t>(4, t.events.size());
  if (t.chains.empty() || t.frames == 0) return SvgHeader(W, H, title) + "</svg>\n";
  // One scale for both views: extents relative to the first chain's root.
  auto root_z = [&](int f) { return t.chains[0].positions_cm[static_cast<size_t>(f) * t.chains[0].point_names.size() * 3 + 2]; };
  double zmin = 1e300, zmax = -1e300, ymax = 1, xmax = 1;
  for (int f = 0; f < t.frames; ++f) {
    for (const ChainTrack& c : t.chains) {
      for (size_t k = 0; k < c.point_names.size(); ++k) {
        const double* p = &c.positions_cm[(static_cast<size_t>(f) * c.point_names.size() + k) * 3];
        zmin = std::min(zmin, p[2] - root_z(f));
        zmax = std::max(zmax, p[2] - root_z(f));
        ymax = std::max(ymax, p[1]);
        xmax = std::max(xmax, std::fabs(p[0]));
      }
    }
  }
  const double span = std::max({zmax - zmin, ymax, 2 * xmax, 1.0}) * 1.1;
  const double zc = (zmin + zmax) / 2;
  std::string s = SvgHeader(W, H, title);
  const char* colours[] = {"#d62728", "#1f77b4", "#ff7f0e", "#17becf", "#7f7f7f"};
  for (size_t e = 0; e < n_events; ++e) {
    const int f = static_cast<int>(std::lround(t.events[e].time * t.frames)) % t.frames;
    const double rz = root_z(f);
    const Frame2 side{zc - span / 2, zc + span / 2, 0, span, static_cast<double>(e * panel + 10), 40.0, panel - 20.0, 230.0};
    const Frame2 top{zc - span / 2, zc + span / 2, -span / 2, span / 2, static_cast<double>(e * panel + 10), 290.0,
                     panel - 20.0, 230.0};
    absl::StrAppendFormat(&s, "<g><title>%s</title>\n", t.events[e].name);
    absl::StrAppendFormat(&s, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#8b6d4c\" stroke-width=\"2\"/>\n",
                          side.X(zc - span / 2), side.Y(0), side.X(zc + span / 2), side.Y(0));
    for (size_t ci = 0; ci < t.chains.size(); ++ci) {
      const ChainTrack& c = t.chains[ci];
      const char* colour = c.kind == "trunk" ? "#2ca02c" : colours[ci % 5];
      std::vector<std::pair<double, double>> a, b;
      for (size_t k = 0; k < c.point_names.size(); ++k) {
        const double* p = &c.positions_cm[(static_cast<size_t>(f) * c.point_names.size() + k) * 3];
        a.push_back({side.X(p[2] - rz), side.Y(p[1])});
        b.push_back({top.X(p[2] - rz), top.Y(p[0])});
      }
      const char* style = c.kind == "trunk" ? "stroke-width=\"5\" stroke-opacity=\"0.5\"" : "stroke-width=\"2\"";
      s += Polyline(a, colour, style);
      s += Polyline(b, colour, style);
    }
    absl::StrAppendFormat(&s, "<text x=\"%d\" y=\"%d\" text-anchor=\"middle\">%s (t = %.2f)</text></g>\n",
                          static_cast<int>(e) * panel + panel / 2, H - 12, t.events[e].name, t.events[e].time);
  }
  s += "<text x=\"10\" y=\"36\" fill=\"#555\">side view (travel to the right)</text>\n"
       "<text x=\"10\" y=\"286\" fill=\"#555\">top view (the animal's left up)</text>\n</svg>\n";
  return s;
}

std::string QuadTrackwaySvg(const std::string& title, const Trackway& pes, const Trackway& manus) {
  const int W = 1000, H = 400;
  double zmin = 1e300, zmax = -1e300, xmax = 1;
  for (const Trackway* t : {&pes, &manus})
    for (const auto* v : {&t->right_prints_cm, &t->left_prints_cm})
      for (const Vec3& p : *v) {
        zmin = std::min(zmin, p.z);
        zmax = std::max(zmax, p.z);
        xmax = std::max(xmax, std::fabs(p.x));
      }
  const double pad = 0.1 * (zmax - zmin + 1);
  const double half = std::max(xmax * 1.6, (zmax - zmin + 2 * pad) * (H - 140.0) / (W - 40.0) / 2);
  const Frame2 fr{zmin - pad, zmax + pad, -half, half, 20, 40, W - 40.0, H - 140.0};
  std::string s = SvgHeader(W, H, title);
  absl::StrAppendFormat(&s, "<line x1=\"20\" y1=\"%.1f\" x2=\"%d\" y2=\"%.1f\" stroke=\"#bbb\" stroke-dasharray=\"4,4\"/>\n",
                        fr.Y(0), W - 20, fr.Y(0));
  const double r = 6;
  for (const auto& [t, manus_prints] : {std::pair{&pes, false}, std::pair{&manus, true}}) {
    for (const auto& [v, colour, label] :
         {std::tuple{&t->right_prints_cm, "#d62728", "R"}, std::tuple{&t->left_prints_cm, "#1f77b4", "L"}}) {
      for (size_t i = 0; i < v->size(); ++i) {
        const double cx = fr.X((*v)[i].z), cy = fr.Y((*v)[i].x);
        if (manus_prints) {
          absl::StrAppendFormat(&s, "<ellipse cx=\"%.1f\" cy=\"%.1f\" rx=\"%.1f\" ry=\"%.1f\" fill=\"%s\" fill-opacity=\"0.6\"><title>manus %s%zu</title></ellipse>\n",
                                cx, cy, r, r * 0.7, colour, label, i);
        } else {
          absl::StrAppendFormat(&s, "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"%s\"><title>pes %s%zu</title></rect>\n",
                                cx - r, cy - r * 0.7, 2 * r, 1.4 * r, colour, label, i);
        }
      }
    }
  }
  absl::StrAppendFormat(&s, "<text x=\"20\" y=\"%d\">pes: stride %.1f cm, pace %.1f cm, gauge %.1f cm, pace angle %.1f deg</text>\n",
                        H - 70, pes.stride_cm, pes.pace_cm, pes.gauge_cm, pes.pace_angle_deg);
  absl::StrAppendFormat(&s, "<text x=\"20\" y=\"%d\">manus: stride %.1f cm, pace %.1f cm, gauge %.1f cm, pace angle %.1f deg</text>\n",
                        H - 48, manus.stride_cm, manus.pace_cm, manus.gauge_cm, manus.pace_angle_deg);
  absl::StrAppendFormat(&s, "<text x=\"20\" y=\"%d\" fill=\"#555\">top view, travel to the right; squares pes, ellipses manus; red right, blue left</text>\n</svg>\n",
                        H - 20);
  return s;
}

}  // namespace gaga
