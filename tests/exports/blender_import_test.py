# Imports GAGA's animation exports with Blender's own importers and compares
# every joint's world position at every frame with animation.csv.
#
#   blender -b --factory-startup --python-exit-code 1 --python blender_import_test.py -- FORMAT DIR...
#
# FORMAT is "bvh" (io_anim_bvh, the File > Import > Motion Capture (.bvh)
# operator with its defaults: forward -Z, up Y, scale 1, so one Blender unit is
# one of our centimetres) or "gltf" (io_import_scene_gltf2 with its defaults
# but Shading "Flat", metres). Each DIR holds one job's animation.csv and animation.bvh /
# animation.glb. A joint is the CSV point of the same name (the quadruped's
# hind_root and fore_root are the CSV's trunk_hind_root and trunk_fore_root).
# Exits non-zero (an exception) when a joint is missing, a CSV point has no
# joint, or any position differs by more than TOLERANCE_CM.
import builtins
import csv
import math
import os
import sys

import bpy
from bpy_extras.io_utils import axis_conversion
from mathutils import Vector

TOLERANCE_CM = 0.1


def read_csv(path):
    # The export starts with "# " provenance lines, as pandas' comment="#" skips them.
    with open(path, newline="") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    return rows


def csv_points(rows):
    """CSV point name -> list over frames of (x, y, z) in cm."""
    names = [c[: -len("_x_cm")] for c in rows[0] if c.endswith("_x_cm")]
    return {n: [(float(r[n + "_x_cm"]), float(r[n + "_y_cm"]), float(r[n + "_z_cm"])) for r in rows] for n in names}


def csv_name(joint, points):
    for candidate in (joint, "trunk_" + joint):
        if candidate in points:
            return candidate
    raise AssertionError("joint %r has no CSV point" % joint)


def import_bvh(path):
    # Debian's Blender 3.4.1 importer opens the file with mode 'rU', which
    # Python 3.11 rejects: drop the 'U' for that call only.
    real_open = builtins.open

    def open_without_u(file, mode="r", *args, **kwargs):
        if isinstance(mode, str):
            mode = mode.replace("U", "")
        return real_open(file, mode, *args, **kwargs)

    builtins.open = open_without_u
    try:
        result = bpy.ops.import_anim.bvh(filepath=path)
    finally:
        builtins.open = real_open
    assert result == {"FINISHED"}, result
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    # The operator's default axes: BVH -Z forward, Y up, into Blender's frame.
    to_ours = axis_conversion(from_forward="-Z", from_up="Y").to_4x4().inverted()

    def positions(frame):
        bpy.context.scene.frame_set(frame + 1)  # BVH frame 0 is Blender frame 1 (frame_start)
        return {pb.name: to_ours @ (arm.matrix_world @ pb.head) for pb in arm.pose.bones}

    leaves = {pb.name for pb in arm.pose.bones if not pb.children}
    return [pb.name for pb in arm.pose.bones], leaves, positions, 1.0


def import_gltf(path, frame_time):
    # Shading "Flat" (our spindles have no normals, so glTF shades them flat):
    # with the default "Normals" Debian 12's importer calls numpy.bool, which
    # numpy 1.24 removed, and fails on any mesh.
    result = bpy.ops.import_scene.gltf(filepath=path, import_shading="FLAT")
    assert result == {"FINISHED"}, result
    objects = [o for o in bpy.context.scene.objects]
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base

    def positions(frame):
        at = frame * frame_time * fps  # keys at t = f * frame_time, Blender frame t * fps
        whole = math.floor(at)
        bpy.context.scene.frame_set(whole, subframe=at - whole)
        out = {}
        for o in objects:
            p = o.matrix_world.translation
            out[o.name] = Vector((p.x, p.z, -p.y))  # Blender Z-up back to glTF's Y-up
        return out

    leaves = {o.name for o in objects if not o.children}
    return [o.name for o in objects], leaves, positions, 100.0


def check(fmt, directory):
    rows = read_csv(os.path.join(directory, "animation.csv"))
    points = csv_points(rows)
    frames = len(rows)
    frame_time = float(rows[1]["time_s"]) - float(rows[0]["time_s"]) if fmt == "gltf" else None
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if fmt == "bvh":
        joints, leaves, positions, scale = import_bvh(os.path.join(directory, "animation.bvh"))
    else:
        joints, leaves, positions, scale = import_gltf(os.path.join(directory, "animation.glb"), frame_time)
    mapping = {j: csv_name(j, points) for j in joints}
    covered = set(mapping.values())
    # Every CSV point is a joint; a limb chain's "<chain>_root" is its body
    # frame's origin, which is the root joint (biped) or a trunk end.
    missing = [p for p in points if p not in covered and not p.endswith("_root")]
    assert not missing, "CSV points without a joint: %s" % missing
    worst, worst_at, worst_end = 0.0, None, 0.0
    for frame in range(frames):
        pos = positions(frame)
        for j in joints:
            got = scale * pos[j]
            want = points[mapping[j]][frame]
            d = math.dist((got.x, got.y, got.z), want)
            if j in leaves:
                worst_end = max(worst_end, d)
            if d > worst:
                worst, worst_at = d, (j, frame, tuple(round(v, 3) for v in got), want)
    print("%s %s: %d joints (%d end effectors) x %d frames: worst %.5f cm (end effectors %.5f cm) at %s"
          % (fmt, os.path.basename(directory), len(joints), len(leaves), frames, worst, worst_end, worst_at))
    assert worst <= TOLERANCE_CM, "%s: %s: worst %.4f cm > %.1f cm at %s" % (fmt, directory, worst, TOLERANCE_CM,
                                                                              worst_at)
    return len(joints), frames, worst


def main():
    argv = sys.argv[sys.argv.index("--") + 1:]
    fmt, directories = argv[0], argv[1:]
    assert fmt in ("bvh", "gltf"), fmt
    assert directories, "no export directories given"
    results = [check(fmt, d) for d in directories]
    print("%d passed, 0 failed" % len(results))


main()
