// animation.glb through three.js's own GLTFLoader (the dashboard's three
// package, web/node_modules/three): for each export directory, parses the
// .glb with GLTFLoader.parse, checks one node per joint (every CSV point is a
// node), one rotation track per node and a position track where the joint
// translates, keys at time_s of animation.csv, then plays the clip with an
// AnimationMixer and compares every node's world position at every frame with
// the CSV to TOLERANCE_CM.
//
//   node gltf_three_test.mjs --three WEB/node_modules/three DIR...
//
// Exit 77 (skipped) when the three package is missing, except under CI=true.
import assert from 'node:assert/strict';
import { existsSync, readFileSync } from 'node:fs';
import path from 'node:path';
import { pathToFileURL } from 'node:url';

const TOLERANCE_CM = 0.1;

// Options: --three DIR (required); --file NAME (default animation.glb);
// --foreign: NAME was written by another tool (Assimp's conversion of our
// BVH): only the positions are compared, for every node named as a CSV point
// (others, such as Assimp's EndSite_* nodes, are skipped); --cm-per-unit N
// (default 100: glTF's metres; Assimp keeps the BVH's centimetres, 1).
const args = process.argv.slice(2);
const option = (name, fallback) => {
  const i = args.indexOf(name);
  if (i < 0) return fallback;
  const v = args[i + 1];
  args.splice(i, 2);
  return v;
};
const threeDir = option('--three', null);
const fileName = option('--file', 'animation.glb');
const cmPerUnit = Number(option('--cm-per-unit', '100'));
const foreignAt = args.indexOf('--foreign');
const foreign = foreignAt >= 0;
if (foreign) args.splice(foreignAt, 1);
assert.ok(threeDir, 'usage: gltf_three_test.mjs --three DIR [--file NAME] [--foreign] EXPORT_DIR...');
const dirs = args;
const loaderPath = path.join(threeDir, 'examples/jsm/loaders/GLTFLoader.js');
if (!existsSync(loaderPath)) {
  console.log(`three.js not found at ${threeDir} (build the web_vendor target: npm ci in web/): skipped`);
  process.exit(process.env.CI ? 1 : 77);
}
const THREE = await import(pathToFileURL(path.join(threeDir, 'build/three.module.js')).href);
const { GLTFLoader } = await import(pathToFileURL(loaderPath).href);

function readCsv(file) {
  // The export starts with "# " provenance lines (skipped, as pandas' comment="#" does).
  const lines = readFileSync(file, 'utf8').trim().split('\n').filter((l) => !l.startsWith('#'));
  const header = lines[0].split(',');
  const rows = lines.slice(1).map((l) => l.split(',').map(Number));
  const col = (name) => {
    const i = header.indexOf(name);
    assert.ok(i >= 0, `${file}: no column ${name}`);
    return rows.map((r) => r[i]);
  };
  const points = header.filter((h) => h.endsWith('_x_cm')).map((h) => h.slice(0, -5));
  return { rows, col, points };
}

function parse(buffer) {
  const ab = buffer.buffer.slice(buffer.byteOffset, buffer.byteOffset + buffer.byteLength);
  return new Promise((resolve, reject) => new GLTFLoader().parse(ab, '', resolve, reject));
}

// The CSV point of a joint: its own name, or the trunk's ends for the
// quadruped's hind_root and fore_root; null when there is none.
function csvPointOrNull(name, points) {
  for (const p of [name, `trunk_${name}`]) if (points.includes(p)) return p;
  return null;
}
function csvPoint(name, points) {
  const p = csvPointOrNull(name, points);
  if (p === null) throw new Error(`node ${name} has no CSV point`);
  return p;
}

let passed = 0;
for (const dir of dirs) {
  const csv = readCsv(path.join(dir, 'animation.csv'));
  const times = csv.col('time_s');
  const frames = times.length;
  const gltf = await parse(readFileSync(path.join(dir, fileName)));
  const json = gltf.parser.json;
  // Nodes: one per joint, and every CSV point but the limb roots (their body
  // frames' origins) is one.
  const allNames = json.nodes.map((n) => n.name);
  assert.equal(new Set(allNames).size, allNames.length, `${dir}: duplicate node names`);
  const names = foreign ? allNames.filter((n) => csvPointOrNull(n, csv.points) !== null) : allNames;
  const mapped = new Set(names.map((n) => csvPoint(n, csv.points)));
  const missing = csv.points.filter((p) => !mapped.has(p) && !p.endsWith('_root'));
  assert.deepEqual(missing, [], `${dir}: CSV points without a node`);
  // Tracks: a quaternion track per node, a position track for each node that
  // translates, all LINEAR with one key per CSV row at its time_s.
  assert.equal(gltf.animations.length, 1, `${dir}: one animation`);
  const clip = gltf.animations[0];
  const byName = new Map(clip.tracks.map((t) => [t.name, t]));
  if (!foreign) {
    for (const n of names) assert.ok(byName.has(`${n}.quaternion`), `${dir}: no rotation track for ${n}`);
    const positionTracks = clip.tracks.filter((t) => t.name.endsWith('.position'));
    assert.ok(positionTracks.length >= 1, `${dir}: the root must translate`);
    assert.equal(clip.tracks.length, names.length + positionTracks.length, `${dir}: unexpected tracks`);
    for (const t of clip.tracks) {
      assert.equal(t.getInterpolation(), THREE.InterpolateLinear, `${t.name}: not LINEAR`);
      assert.equal(t.times.length, frames, `${t.name}: keys`);
      for (let f = 0; f < frames; ++f) assert.ok(Math.abs(t.times[f] - times[f]) < 1e-5, `${t.name}: key ${f}`);
    }
  }
  // Play it: world positions against the CSV at every frame.
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  const objects = names.map((n) => gltf.scene.getObjectByName(n));
  objects.forEach((o, i) => assert.ok(o, `${dir}: no object for node ${names[i]}`));
  const columns = names.map((n) => {
    const p = csvPoint(n, csv.points);
    return [csv.col(`${p}_x_cm`), csv.col(`${p}_y_cm`), csv.col(`${p}_z_cm`)];
  });
  let worst = 0;
  let worstAt = '';
  const v = new THREE.Vector3();
  for (let f = 0; f < frames; ++f) {
    mixer.setTime(times[f]);
    gltf.scene.updateMatrixWorld(true);
    objects.forEach((o, i) => {
      o.getWorldPosition(v);
      const d = Math.hypot(cmPerUnit * v.x - columns[i][0][f], cmPerUnit * v.y - columns[i][1][f],
                           cmPerUnit * v.z - columns[i][2][f]);
      if (d > worst) {
        worst = d;
        worstAt = `${names[i]} frame ${f}`;
      }
    });
  }
  console.log(`three.js ${path.basename(dir)}/${fileName}: ${names.length} nodes, ${clip.tracks.length} tracks x ${frames} keys: ` +
              `worst ${worst.toFixed(5)} cm at ${worstAt}`);
  assert.ok(worst <= TOLERANCE_CM, `${dir}: worst ${worst} cm at ${worstAt}`);
  ++passed;
}
assert.ok(passed > 0, 'no export directories given');
console.log(`${passed} passed, 0 failed`);
