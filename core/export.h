// Exports of a gait a lab uses: CSV and BVH animation files and SVG pictures.
// Pure functions returning the file text; no I/O.
#ifndef GAGA_CORE_EXPORT_H_
#define GAGA_CORE_EXPORT_H_

#include <string>

#include "core/animate.h"
#include "core/ga.h"
#include "core/model.h"
#include "core/organize.h"

namespace gaga {

// Footfall numbers over three strides (§12): prints at each touchdown.
struct Trackway {
  std::vector<Vec3> right_prints_cm;  // end-effector positions at RD, one per stride
  std::vector<Vec3> left_prints_cm;   // at LD
  double stride_cm = 0;               // same-side print to print
  double pace_cm = 0;                 // contralateral print to print
  double gauge_cm = 0;                // lateral distance between the left and right print lines
  double pace_angle_deg = 0;          // angle at a left print between the lines to the two neighbouring right prints
};
Trackway ComputeTrackway(const GaitAnimation& anim, int strides = 3);

// One row per frame: time, root pose (cm, deg), stance flags, both limbs' FDOF
// values and joint world positions (cm).
std::string AnimationCsv(const Limb& right, const GaitAnimation& anim);

// BVH (Biovision hierarchy) of the skeleton and motion, centimetres: a 6-channel
// root with the right ("_r") and left ("_l") chains below it. Each joint's
// OFFSET is its base translation and its position channels add R(base.r) * rom.t;
// rotation channels are Zrotation Yrotation Xrotation (R = Rz Ry Rx), degrees.
// One cycle at cycle_seconds.
std::string AnimationBvh(const Limb& right, const GaitAnimation& anim, double cycle_seconds = 1.0);

// A viewer-neutral animation: named chains of points per frame, the key
// events and the foot prints. Bipeds have chains "right" and "left";
// quadrupeds "hind_right", "hind_left", "fore_right", "fore_left" and "trunk".
struct ChainTrack {
  std::string name;
  std::string kind;                      // "limb" or "trunk"
  std::vector<std::string> point_names;  // limbs: "root", then the joints root to end effector
  std::vector<double> positions_cm;      // (frames x points x 3) world positions, cm
  std::vector<uint8_t> stance;           // (frames) 1 while the end effector is down; empty for the trunk
};
struct TrackEvent {
  std::string name;   // RD, RLU, RLD, RU (right-limb events of the chain's system)
  std::string chain;  // the chain whose touchdown/lift-off it is
  double time = 0;    // stride fraction in [0, 1)
};
struct TrackPrint {
  std::string chain;
  Vec3 position_cm;
  double time = 0;  // touchdown time, stride fraction
};
struct SkeletonTrack {
  int frames = 0;
  std::vector<double> time;  // (frames) stride fraction
  std::vector<ChainTrack> chains;
  std::vector<TrackEvent> events;
  std::vector<TrackPrint> prints;
};
// The biped's track: chains "right" and "left" (prefixed "<prefix>_" when
// prefix is non-empty, e.g. "hind"), events RD, RLU, RLD, RU of the right limb
// and LD, LU of the left, and the two prints of the cycle.
SkeletonTrack BipedSkeletonTrack(const Limb& right, const GaitAnimation& anim, const std::string& prefix = "");

// animation.json ("format": "gaga-animation", "version": 1): the track with
// units (cm, stride fraction) and axes (x lateral, y up, z forward, §1).
// `kind` is "biped" or "quad"; cycle_seconds is the duration of one stride.
std::string AnimationJson(const std::string& model, const std::string& kind, double cycle_seconds,
                          const SkeletonTrack& track);

// One row per frame: frame, t, then every chain's points (x, y, z cm, named
// <chain>_<point>_x_cm ...), then each limb chain's stance flag.
std::string SkeletonTrackCsv(const SkeletonTrack& track);

// The frames of a four-limb cycle for the BVH: both systems' animations, the
// fore frame shown at each world frame, and the fore body frame in the world.
struct QuadAnimationFrames {
  const GaitAnimation* hind = nullptr;
  const GaitAnimation* fore = nullptr;
  std::vector<int> fore_frame;  // (frames) fore animation frame at world frame w
  std::vector<Transform> X_WF;  // (frames) fore body frame in the world, cm
};
// BVH of the whole skeleton: ROOT hind_root (the hind body frame) with the
// hind chains (_hr, _hl) and a 6-channel JOINT fore_root (the fore body frame
// relative to the hind one; the trunk is not rigid) with the fore chains
// (_fr, _fl). Conventions as AnimationBvh.
std::string QuadAnimationBvh(const Limb& hind_right, const Limb& fore_right, const QuadAnimationFrames& frames,
                             double cycle_seconds = 1.0);

// Side view (z forward, y up) and top view (z forward, x lateral) of every
// chain at the frames of the track's first four events (RD, RLU, RLD, RU of
// its first chain), each pose drawn relative to its first chain's root.
std::string SkeletonKeyPosesSvg(const std::string& title, const SkeletonTrack& track);

// Top view of a quadruped's trackway: pes prints (squares) and manus prints
// (ellipses), with stride, pace, gauge and pace angle of each pair.
std::string QuadTrackwaySvg(const std::string& title, const Trackway& pes, const Trackway& manus);

// Side view (z forward, y up) of the key poses RD, RLU, RLD, RU and mid-swing
// as stick skeletons over the ground line.
std::string KeyPosesSvg(const std::string& title, const GaitAnimation& anim);
// Top view of the footfall trackway with stride, gauge and pace angle.
std::string TrackwaySvg(const std::string& title, const Trackway& trackway, bool manus);
// Best and mean fitness against iteration.
std::string ConvergenceSvg(const std::string& title, const ConvergenceTrace& trace);
// The explored space's boxes projected on the sagittal plane (z, y), and the
// constrained samples coloured by minimum RMS orientation change
// (green < 15 deg < purple < 30 < yellow < 45 < red, as the dissertation).
std::string SpaceSvg(const std::string& title, const LimbSpace& space, const ConstrainedSpace& cs);

}  // namespace gaga

#endif  // GAGA_CORE_EXPORT_H_
