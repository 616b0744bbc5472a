// animation.glb: a posed skeleton (core/export.h) as one glTF 2.0 binary
// file, which three.js, Blender and web viewers open.
//
// Layout: one node per skeleton joint, named as the joint, with its children
// by the hierarchy; scene 0 holds the root. Each node's static TRS is its
// pose at the first frame, so a viewer that does not play animations still
// shows a standing animal. One animation, "walk", has per joint a rotation
// channel and, for the root and every joint that translates, a translation
// channel; all samplers are LINEAR over the keys t_f = f * cycle_seconds /
// frames (f = 0 .. frames - 1). Each joint carries a small mesh, a spindle
// from the joint to each child's rest position (or to its end site), so the
// skeleton is visible; no skin, no textures.
//
// Units and axes: metres (our centimetres / 100); glTF's axes are ours
// (y up, z forward, +x the animal's left), so no axis conversion is applied.
// Floats are IEEE-754 single precision, little-endian, as glTF requires.
//
// Pure function, no I/O; thread-compatible. core never depends on protobuf,
// gRPC or SQLite: the JSON chunk is written here directly.
#ifndef GAGA_CORE_GLTF_H_
#define GAGA_CORE_GLTF_H_

#include <string>

#include "core/export.h"

namespace gaga {

// The .glb bytes. `name` names the scene (e.g. the model's display name).
// Requires skeleton.frames >= 1 and cycle_seconds > 0.
std::string SkeletonGlb(const PosedSkeleton& skeleton, double cycle_seconds, const std::string& name);

}  // namespace gaga

#endif  // GAGA_CORE_GLTF_H_
