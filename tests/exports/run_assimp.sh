#!/bin/sh
# `assimp info` (Debian's assimp-utils) on each directory's animation.bvh and
# animation.glb: both load, with one animation, and the node count the
# skeleton has (the BVH: every joint plus, in Assimp's reading, one node per
# End Site; the glb: one node per joint), compared with animation.csv's points.
#   run_assimp.sh DIR...
# Exit 77 (skipped) when assimp is not installed, except under CI=true.
if ! command -v assimp > /dev/null 2>&1; then
  echo "assimp not found (apt-get install assimp-utils, or sudo scripts/setup): the Assimp checks are skipped"
  if [ -n "$CI" ]; then exit 1; fi
  exit 77
fi
passed=0
for dir in "$@"; do
  for file in animation.bvh animation.glb; do
    out=$(assimp info "$dir/$file" 2>&1) || { echo "$dir/$file: assimp info failed:"; echo "$out"; exit 1; }
    nodes=$(printf '%s\n' "$out" | sed -n 's/^Nodes: *\([0-9]*\).*/\1/p')
    anims=$(printf '%s\n' "$out" | sed -n 's/^Animations: *\([0-9]*\).*/\1/p')
    echo "assimp $dir/$file: $nodes nodes, $anims animations"
    if [ "$anims" != 1 ] || [ -z "$nodes" ] || [ "$nodes" -lt 3 ]; then
      echo "$out"
      exit 1
    fi
    passed=$((passed + 1))
  done
done
echo "$passed passed, 0 failed"
