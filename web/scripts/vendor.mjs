// Copies the files the dashboard loads at run time from node_modules/ (installed
// by `npm ci` from package-lock.json) into vendor/, which gaga-server serves
// with the rest of web/. No network at run time: the page imports only these.
//
//   node scripts/vendor.mjs [--check]
//
// --check only verifies that vendor/ is complete (exit 1 otherwise).
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const web = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
const files = [
  ['three/build/three.module.js', 'three/three.module.js'],
  ['three/build/three.core.js', 'three/three.core.js'],
  ['three/examples/jsm/controls/OrbitControls.js', 'three/addons/controls/OrbitControls.js'],
  ['three/LICENSE', 'three/LICENSE'],
  ['uplot/dist/uPlot.esm.js', 'uplot/uPlot.esm.js'],
  ['uplot/dist/uPlot.min.css', 'uplot/uPlot.min.css'],
  ['uplot/LICENSE', 'uplot/LICENSE'],
];

const check = process.argv.includes('--check');
let missing = 0;
for (const [from, to] of files) {
  const src = path.join(web, 'node_modules', from);
  const dst = path.join(web, 'vendor', to);
  if (check) {
    if (!fs.existsSync(dst)) {
      console.error(`vendor: missing ${path.relative(web, dst)}`);
      missing++;
    }
    continue;
  }
  if (!fs.existsSync(src)) {
    console.error(`vendor: ${from} is not installed; run 'npm ci' in web/ first`);
    process.exit(1);
  }
  fs.mkdirSync(path.dirname(dst), { recursive: true });
  fs.copyFileSync(src, dst);
}
if (check && missing) process.exit(1);
if (!check) console.log(`vendor: copied ${files.length} files into ${path.relative(process.cwd(), path.join(web, 'vendor')) || 'vendor'}/`);
