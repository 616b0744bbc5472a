#!/bin/sh
# `assimp info` (Debian's assimp-utils) on each directory's animation.bvh and
# animation.glb: each loads with one animation, one animation channel per
# joint, and the node count of the skeleton (the glb: one node per joint; the
# BVH: one per joint and one per End Site, as Assimp reads it). The joints
# are animation.csv's points less the limb chains' roots (their body frames'
# origins, which are joints of their own); the end effectors are its stance
# columns. With --three DIR (three.js) and node installed, each BVH is also
# converted by `assimp export` to glTF and gltf_three_test.mjs --foreign
# compares Assimp's reading of every joint at every frame with the CSV.
#   run_assimp.sh [--three DIR] DIR...
# Exit 77 (skipped) when assimp is not installed, except under CI=true.
if ! command -v assimp > /dev/null 2>&1; then
  echo "assimp not found (apt-get install assimp-utils, or sudo scripts/setup): the Assimp checks are skipped"
  if [ -n "$CI" ]; then exit 1; fi
  exit 77
fi
three=""
if [ "$1" = --three ]; then three=$2; shift 2; fi
here=$(dirname "$0")
field() { printf '%s\n' "$1" | sed -n "s/^$2: *\([0-9]*\).*/\1/p"; }
passed=0
for dir in "$@"; do
  header=$(grep -v '^#' "$dir/animation.csv" | head -1 | tr ',' '\n')
  joints=$(printf '%s\n' "$header" | sed -n 's/_x_cm$//p' | grep -c -v -E '^(hind|fore)_(right|left)_root$')
  ends=$(printf '%s\n' "$header" | grep -c '_stance$')
  for file in animation.bvh animation.glb; do
    out=$(assimp info "$dir/$file" 2>&1) || { echo "$dir/$file: assimp info failed:"; echo "$out"; exit 1; }
    nodes=$(field "$out" Nodes)
    anims=$(field "$out" Animations)
    channels=$(field "$out" "Animation Channels")
    want_nodes=$joints
    [ "$file" = animation.bvh ] && want_nodes=$((joints + ends))
    echo "assimp $dir/$file: $nodes nodes (want $want_nodes), $anims animation, $channels channels (want $joints)"
    if [ "$anims" != 1 ] || [ "$nodes" != "$want_nodes" ] || [ "$channels" != "$joints" ]; then
      printf '%s\n' "$out" | grep -v '%$'
      exit 1
    fi
    passed=$((passed + 1))
  done
  if [ -n "$three" ] && command -v node > /dev/null 2>&1 && [ -d "$three" ]; then
    converted=$(mktemp -d)
    cp "$dir/animation.csv" "$converted/"
    assimp export "$dir/animation.bvh" "$converted/animation_bvh.glb" -fglb2 > /dev/null 2>&1 ||
      { echo "$dir: assimp export of animation.bvh failed"; rm -rf "$converted"; exit 1; }
    node "$here/gltf_three_test.mjs" --three "$three" --file animation_bvh.glb --foreign --cm-per-unit 1 "$converted" \
      > "$converted/log" 2>&1
    status=$?
    grep -v "passed, 0 failed" "$converted/log" | sed "s|$(basename "$converted")/animation_bvh.glb|$(basename "$dir")/animation.bvh via assimp export|"
    rm -rf "$converted"
    [ "$status" = 0 ] || { echo "$dir: Assimp's reading of animation.bvh differs from the CSV"; exit 1; }
    passed=$((passed + 1))
  fi
done
[ "$passed" -gt 0 ] || { echo "no export directories given"; exit 1; }
echo "$passed passed, 0 failed"
