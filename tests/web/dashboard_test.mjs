// The dashboard in a real browser: Debian's chromium driven by playwright-core,
// against a real gaga-server (the built binary) on free loopback ports with a
// temp SQLite file, a bearer token, and real small jobs. Screenshots of every
// view go to --artifacts; with GAGA_SCREENSHOTS=1 the main views also go to
// web/screenshots/ (the pictures web/README.md shows).
//
//   node tests/web/dashboard_test.mjs --server build/server/gaga-server --web-dir web --artifacts DIR
//
// Exits 77 (ctest: skipped) when chromium, playwright-core (web/node_modules)
// or web/vendor is missing, unless CI is set, where that is a failure.
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import { createRequire } from 'node:module';
import os from 'node:os';
import path from 'node:path';
import { after, before, describe, it } from 'node:test';
import { fileURLToPath, pathToFileURL } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const arg = (name, fallback) => {
  const i = process.argv.indexOf(`--${name}`);
  return i > 0 ? process.argv[i + 1] : fallback;
};
const serverBin = path.resolve(arg('server', path.join(here, '../../build/server/gaga-server')));
const webDir = path.resolve(arg('web-dir', path.join(here, '../../web')));
const artifacts = path.resolve(arg('artifacts', path.join(os.tmpdir(), 'gaga-web-artifacts')));
const chromiumPath = process.env.GAGA_CHROMIUM || '/usr/bin/chromium';
const TOKEN = 'web-test-token';

function skip(reason) {
  if (process.env.CI) {
    console.error(`web tests cannot run under CI: ${reason}`);
    process.exit(1);
  }
  console.log(`SKIP: ${reason}`);
  process.exit(77);
}
if (!fs.existsSync(chromiumPath)) skip(`no chromium at ${chromiumPath} (apt-get install chromium)`);
if (!fs.existsSync(serverBin)) skip(`no gaga-server at ${serverBin}`);
let chromium;
try {
  ({ chromium } = createRequire(path.join(webDir, 'package.json'))('playwright-core'));
} catch {
  skip('playwright-core is not installed in web/node_modules (the build runs npm ci there)');
}
for (const f of ['vendor/three/three.module.js', 'vendor/uplot/uPlot.esm.js']) {
  if (!fs.existsSync(path.join(webDir, f))) skip(`web/${f} is missing (the build copies it from node_modules)`);
}

// Small real jobs (tests/server/api/service_test.cc kSmallJob and heavier kin).
const SMALL = { model: 'tyrannosaurus', explore: { angular_resolution_deg: 8 }, ga: { population: 200, iterations: 300, seed: 1 } };
const LONG = { model: 'tyrannosaurus', explore: { angular_resolution_deg: 8 }, ga: { population: 1000, iterations: 10000000 } };

let server, base, tmp, context, page;

// Starts gaga-server on `httpPort` (0: a free one) with the suite's database;
// resolves to {proc, base} once it listens.
async function startServer(httpPort) {
  const proc = spawn(serverBin, ['serve', '--grpc-listen', '127.0.0.1:0', '--http-listen', `127.0.0.1:${httpPort}`,
    '--db', path.join(tmp, 'gaga.db'), '--web-dir', webDir, '--workers', '2', '--token', TOKEN, '--drain-seconds', '0'],
  { stdio: ['ignore', 'pipe', 'pipe'] });
  proc.stderr.pipe(fs.createWriteStream(path.join(artifacts, 'server.log'), { flags: 'a' }));
  const url = await new Promise((resolve, reject) => {
    let out = '';
    const timer = setTimeout(() => reject(new Error(`gaga-server did not start: ${out}`)), 20000);
    proc.stdout.on('data', (chunk) => {
      out += chunk;
      const m = out.match(/listening grpc (\d+) http (\d+)/);
      if (m) { clearTimeout(timer); resolve(`http://127.0.0.1:${m[2]}`); }
    });
    proc.on('exit', (code) => reject(new Error(`gaga-server exited with ${code}: ${out}`)));
  });
  return { proc, base: url };
}

// Stops the suite's server (SIGTERM: it drains, then exits) and waits for it.
async function stopServer() {
  if (!server || server.exitCode !== null) return;
  const exited = new Promise((r) => server.once('exit', r));
  server.kill('SIGTERM');
  await Promise.race([exited, new Promise((r) => setTimeout(r, 10000))]);
}

// Uncaught page errors and console errors of the current journey. Each journey
// asserts at its end that there were none but those it expects (`allow`:
// patterns of the failed requests it provokes on purpose).
const problems = [];
// Long jobs a journey submits: cancelled when it ends, pass or fail, so a
// failed journey does not hold a worker for the ones after it.
const longJobs = new Set();
async function submitLong(spec) {
  const { id } = await api('POST', '/v1/jobs', spec);
  longJobs.add(id);
  return id;
}
function journey(name, allow, fn) {
  it(name, async () => {
    problems.length = 0;
    try {
      await fn();
    } finally {
      for (const id of longJobs) await api('POST', `/v1/jobs/${id}:cancel`).catch(() => {});
      longJobs.clear();
    }
    const unexpected = problems.filter((p) => !allow.some((re) => re.test(p)));
    assert.deepEqual(unexpected, [], `errors in the page:\n${unexpected.join('\n')}`);
  });
}
// A request the server refuses on purpose (e.g. 400 for a bad field, 401 before the token).
const refused = (status) => new RegExp(`Failed to load resource: the server responded with a status of ${status}\\b`);

async function api(method, route, body) {
  const res = await fetch(`${base}${route}`, {
    method, headers: { Authorization: `Bearer ${TOKEN}`, 'Content-Type': 'application/json' },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const json = await res.json();
  if (!res.ok) throw new Error(`${method} ${route}: ${res.status} ${JSON.stringify(json)}`);
  return json;
}

async function waitJob(id, states, timeoutMs = 60000) {
  const t0 = Date.now();
  for (;;) {
    const j = await api('GET', `/v1/jobs/${id}`);
    if (states.includes(j.state)) return j;
    if (Date.now() - t0 > timeoutMs) throw new Error(`job ${id} stayed ${j.state}`);
    await new Promise((r) => setTimeout(r, 100));
  }
}

// The views web/README.md shows: written to web/screenshots/ under GAGA_SCREENSHOTS=1.
const README_SHOTS = new Set(['jobs-list', 'submit-form', 'job-running', 'job-detail', 'gait-viewer', 'space-viewer', 'plots',
  'quad-plots', 'quad-time-series', 'study-job', 'compare', 'clone']);
async function shot(name, { fullPage = false } = {}) {
  await page.screenshot({ path: path.join(artifacts, `${name}.png`), fullPage });
  if (process.env.GAGA_SCREENSHOTS === '1' && README_SHOTS.has(name)) {
    fs.mkdirSync(path.join(webDir, 'screenshots'), { recursive: true });
    await page.screenshot({ path: path.join(webDir, 'screenshots', `${name}.png`), fullPage });
  }
}

// The error terms shown in an observables table, and its total: the rows must add up.
async function termsOf(tableId) {
  return page.$$eval(`#${tableId} tbody tr[data-observable] td:last-child, #${tableId} tfoot tr[data-row="total"] td:last-child`,
    (cells) => cells.map((c) => Number(c.textContent.replace(/,/g, ''))));
}
function assertTermsAddUp(values, label) {
  const total = values.pop();
  assert.equal(values.length, 6, `${label}: five body terms and the FDOF term`);
  const sum = values.reduce((a, b) => a + b, 0);
  assert.ok(Math.abs(sum - total) <= 0.002 * Math.max(1, Math.abs(total)) + 0.01, `${label}: the terms add up to ${sum}, the total is ${total}`);
}

// In the page: pixel statistics of a WebGL canvas (drawn with
// preserveDrawingBuffer) copied onto a 2D canvas: its size, the fraction of
// pixels that differ from the top-left (background) one, and the number of
// colours at 4 bits a channel; all 0 while the canvas is missing or empty.
function pixelStats(sel) {
  const src = document.querySelector(sel);
  if (!src || !src.width) return { width: 0, height: 0, differ: 0, colours: 0 };
  const c = document.createElement('canvas');
  c.width = src.width;
  c.height = src.height;
  const g = c.getContext('2d');
  g.drawImage(src, 0, 0);
  const d = g.getImageData(0, 0, c.width, c.height).data;
  const bg = [d[0], d[1], d[2]];
  let differ = 0;
  const colours = new Set();
  for (let i = 0; i < d.length; i += 4) {
    if (Math.abs(d[i] - bg[0]) + Math.abs(d[i + 1] - bg[1]) + Math.abs(d[i + 2] - bg[2]) > 30) differ++;
    colours.add(((d[i] >> 4) << 8) | ((d[i + 1] >> 4) << 4) | (d[i + 2] >> 4));
  }
  return { width: c.width, height: c.height, differ: differ / (d.length / 4), colours: colours.size };
}

// Pixel statistics of a WebGL canvas (pixelStats).
async function canvasStats(selector) {
  return page.evaluate(pixelStats, selector);
}

// Opens a view afresh (a reload when the page is already at that URL).
// Resolves after the page has drawn `n` more animation frames (what a paused
// viewer must not change, or what a screenshot must include).
async function animationFrames(n) {
  await page.evaluate((count) => new Promise((resolve) => {
    let k = 0;
    const step = () => (++k >= count ? resolve() : requestAnimationFrame(step));
    requestAnimationFrame(step);
  }), n);
}

// Waits until a WebGL canvas shows more than its background.
async function canvasDrawn(selector) {
  await page.waitForFunction(`(${pixelStats})(${JSON.stringify(selector)}).differ > 0.01`, null, { timeout: 20000 });
}

async function go(hash) {
  const url = `${base}/?poll=250${hash}`;
  if (page.url() === url) await page.reload();
  else await page.goto(url);
}

describe('dashboard', { concurrency: false }, () => {
  let formJobId = '', smallJobId = '', exploreOnlyId = '';

  before(async () => {
    fs.mkdirSync(artifacts, { recursive: true });
    fs.writeFileSync(path.join(artifacts, 'server.log'), '');
    tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'gaga-web-test-'));
    ({ proc: server, base } = await startServer(0));
    context = await chromium.launchPersistentContext(path.join(tmp, 'profile'), {
      executablePath: chromiumPath, headless: true, acceptDownloads: true,
      viewport: { width: 1280, height: 800 },
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
        '--disable-background-networking', '--disable-component-update', '--disable-sync',
        '--enable-unsafe-swiftshader'],
    });
    page = context.pages()[0] || await context.newPage();
    page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
    page.on('console', (m) => {
      if (m.type() === 'error') problems.push(`console error: ${m.text()} (${m.location().url || 'no url'})`);
    });
    page.setDefaultTimeout(20000);
  });

  after(async () => {
    if (context) await context.close();
    await stopServer();
    if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
  });

  journey('submits a job from the form (asking for the token) and its progress bar advances to done', [refused(401)], async () => {
    await go('#/submit');
    await page.selectOption('#f-model', 'tyrannosaurus');
    await page.fill('#f-explore-angular_resolution_deg', '8');
    await page.fill('#f-ga-population', '1000');
    await page.fill('#f-ga-iterations', '60000');
    await page.fill('#f-ga-seed', '3');
    const preview = JSON.parse(await page.textContent('#spec-preview'));
    assert.deepEqual(preview.ga, { population: 1000, iterations: 60000, seed: 3 });
    await shot('submit-form');
    await page.click('#submit-job');
    // The server requires a token: the dialog asks for it, then the submit is retried.
    await page.waitForSelector('#token-dialog[open]');
    await shot('token-dialog');
    await page.fill('#token-input', TOKEN);
    await page.click('#token-ok');
    await page.waitForURL(/#\/jobs\/[0-9a-f]{16}$/);
    formJobId = page.url().split('/').pop();
    // Sample the detail page's progress bar until the job is done.
    const seen = [];
    const t0 = Date.now();
    for (;;) {
      const v = await page.$eval('#job-progress progress', (p) => p.value).catch(() => null);
      const state = await page.textContent('#job-state').catch(() => '');
      if (v !== null) seen.push(v);
      if (state === 'SUCCEEDED') break;
      assert.ok(!['FAILED', 'CANCELLED'].includes(state), `the form job ended ${state}`);
      assert.ok(Date.now() - t0 < 90000, 'the form job did not finish in 90 s');
      await page.waitForFunction((v0) => {  // the next change of the bar or the state
        const p = document.querySelector('#job-progress progress');
        return document.querySelector('#job-state')?.textContent === 'SUCCEEDED' || (p && p.value !== v0);
      }, v, { timeout: 90000 });
    }
    assert.ok(seen.some((v) => v > 0 && v < 1), `no intermediate progress seen: ${seen.slice(0, 50)}`);
    for (let i = 1; i < seen.length; i++) assert.ok(seen[i] >= seen[i - 1] - 1e-9, 'progress went backwards');
    assert.equal(await page.$eval('#job-progress progress', (p) => p.value), 1);
    assert.equal((await page.textContent('#job-progress .ptext')).trim(), 'done');
    // The spec shown is the one submitted.
    const spec = JSON.parse(await page.textContent('#job-spec'));
    assert.equal(spec.ga.iterations, 60000);
    assert.equal(spec.explore.angular_resolution_deg, 8);
    // Stage timings: explore and organize computed the first time.
    assert.equal(await page.locator('#stages-table tbody tr').count(), 5);
    assert.match(await page.textContent('#stages-table tr[data-stage="explore"]'), /computed/);
    await shot('job-detail');
  });

  journey('lists jobs with live progress, filters by state and model, and pages', [], async () => {
    // Five more finished jobs: three explore-only, one dog, one that fails.
    const ids = [];
    for (const seed of [1, 2, 3]) ids.push((await api('POST', '/v1/jobs', { ...SMALL, explore_only: true, ga: { seed } })).id);
    ids.push((await api('POST', '/v1/jobs', { model: 'dog', explore_only: true, explore: { angular_resolution_deg: 10 } })).id);
    const failing = (await api('POST', '/v1/jobs', { ...SMALL, organize: { step_length_hip_heights: 9 } })).id;
    smallJobId = (await api('POST', '/v1/jobs', SMALL)).id;
    for (const id of [...ids, failing, smallJobId]) await waitJob(id, ['SUCCEEDED', 'FAILED', 'CANCELLED']);
    assert.equal((await api('GET', `/v1/jobs/${failing}`)).state, 'FAILED');
    [exploreOnlyId] = ids;

    await go('#/jobs');
    await page.waitForSelector(`#jobs-body tr[data-id="${formJobId}"]`);
    assert.equal(await page.locator('#jobs-body tr').count(), 7);
    const row = page.locator(`#jobs-body tr[data-id="${formJobId}"]`);
    assert.match(await row.textContent(), /SUCCEEDED/);
    assert.match(await row.textContent(), /tyrannosaurus/);
    assert.match(await row.textContent(), /biped \(hind\)/);
    assert.equal(await row.locator('progress').evaluate((p) => p.value), 1);
    // An explore-only job is listed as one, not as a gait job.
    assert.match(await page.textContent(`#jobs-body tr[data-id="${exploreOnlyId}"]`), /explore only \(hind\)/);
    await shot('jobs-list');

    // A job submitted now appears without a reload and shows live progress.
    const live = (await api('POST', '/v1/jobs', { ...LONG, ga: { population: 1000, iterations: 40000 } })).id;
    await page.waitForSelector(`#jobs-body tr[data-id="${live}"]`);
    await page.waitForFunction((id) => {
      const p = document.querySelector(`#jobs-body tr[data-id="${id}"] progress`);
      return p && p.value > 0;
    }, live);
    assert.match(await page.textContent(`#jobs-body tr[data-id="${live}"] .ptext`), /done|%/);
    await waitJob(live, ['SUCCEEDED']);
    await page.waitForFunction((id) => /done/.test(document.querySelector(`#jobs-body tr[data-id="${id}"] .ptext`)?.textContent), live);

    await page.selectOption('#filter-state', 'FAILED');
    await page.waitForFunction(() => document.querySelectorAll('#jobs-body tr').length === 1);
    assert.ok(await page.locator(`#jobs-body tr[data-id="${failing}"]`).count() === 1);
    await page.selectOption('#filter-state', '');
    await page.selectOption('#filter-model', 'dog');
    await page.waitForFunction(() => document.querySelectorAll('#jobs-body tr').length === 1);
    assert.match(await page.textContent('#jobs-body'), /dog/);
    await page.selectOption('#filter-model', '');
    // 8 jobs at 5 per page: two pages.
    await page.selectOption('#page-size', '5');
    await page.waitForFunction(() => document.querySelectorAll('#jobs-body tr').length === 5);
    const first = await page.$$eval('#jobs-body tr', (r) => r.map((x) => x.dataset.id));
    assert.equal(await page.isDisabled('#page-next'), false);
    await page.click('#page-next');
    await page.waitForFunction(() => document.querySelector('#page-label')?.textContent === 'page 2');
    await page.waitForFunction(() => document.querySelectorAll('#jobs-body tr').length === 3);
    const second = await page.$$eval('#jobs-body tr', (r) => r.map((x) => x.dataset.id));
    assert.equal(new Set([...first, ...second]).size, 8, 'pages overlap or lose jobs');
    assert.equal(await page.isDisabled('#page-next'), true);
    await page.click('#page-prev');
    await page.waitForFunction(() => document.querySelector('#page-label')?.textContent === 'page 1');

    // The failed job's detail shows its error.
    await go(`#/jobs/${failing}`);
    await page.waitForSelector('#job-error');
    assert.match(await page.textContent('#job-error'), /FAILED_PRECONDITION|INVALID_ARGUMENT/);
    assert.match(await page.textContent('#job-error'), /organize/);
    await shot('job-failed');
  });

  journey('marks stages served from the cache', [], async () => {
    await go(`#/jobs/${smallJobId}`);
    await page.waitForSelector('#stages-table');
    // The form job had the same explore and organize inputs: both spaces come from the cache.
    assert.match(await page.textContent('#stages-table tr[data-stage="explore"]'), /cache hit/);
    assert.match(await page.textContent('#stages-table tr[data-stage="organize"]'), /cache hit/);
    assert.match(await page.textContent('#stages-table tr[data-stage="find_path"]'), /computed/);
    await shot('job-cached');
  });

  journey('draws the gait viewer, and play advances the frame counter', [], async () => {
    await go(`#/jobs/${formJobId}/gait`);
    await page.waitForSelector('#gait-canvas');
    await page.waitForFunction(() => /frame 1 \//.test(document.querySelector('#gait-frame')?.textContent));
    await canvasDrawn('#gait-canvas');
    const stats = await canvasStats('#gait-canvas');
    assert.ok(stats.width > 300 && stats.height > 200, JSON.stringify(stats));
    assert.ok(stats.differ > 0.01, `the gait canvas looks blank: ${JSON.stringify(stats)}`);
    assert.ok(stats.colours > 8, `the gait canvas has too few colours: ${JSON.stringify(stats)}`);
    // Key-event markers on the timeline.
    const events = await page.$$eval('#gait-markers .marker', (m) => m.map((x) => x.dataset.event));
    for (const e of ['RD', 'RLU', 'RLD', 'RU']) assert.ok(events.includes(e), `no ${e} marker in ${events}`);
    await shot('gait-viewer');
    const before = Number(await page.getAttribute('#gait-frame', 'data-frame'));
    await page.click('#gait-play');
    await page.waitForFunction((f) => Number(document.querySelector('#gait-frame')?.dataset.frame) > f, before, { timeout: 5000 }).catch(() => {});
    const during = Number(await page.getAttribute('#gait-frame', 'data-frame'));
    assert.ok(during > before, `play did not advance the frame (${before} -> ${during})`);
    assert.equal(await page.getAttribute('#gait-play', 'aria-pressed'), 'true');
    await page.click('#gait-play');  // pause
    const paused = await page.getAttribute('#gait-frame', 'data-frame');
    await animationFrames(20);
    assert.equal(await page.getAttribute('#gait-frame', 'data-frame'), paused, 'pause did not stop the animation');
    // Paused, the viewer does not redraw.
    const renders = await page.getAttribute('#gait-canvas', 'data-renders');
    await animationFrames(20);
    assert.equal(await page.getAttribute('#gait-canvas', 'data-renders'), renders, 'a paused viewer redraws');
    // The key-event markers do not overlap.
    const boxes = await page.$$eval('#gait-markers .marker', (m) => m.map((x) => x.getBoundingClientRect().toJSON()));
    for (let i = 0; i < boxes.length; i++) {
      for (let j = i + 1; j < boxes.length; j++) {
        const a = boxes[i], b = boxes[j];
        const overlap = a.left < b.right - 0.5 && b.left < a.right - 0.5 && a.top < b.bottom - 0.5 && b.top < a.bottom - 0.5;
        assert.ok(!overlap, `markers ${i} and ${j} overlap: ${JSON.stringify([a, b])}`);
      }
    }
    // Axes and a scale, the key poses inline, and the frame as a PNG.
    assert.match(await page.textContent('#gait-scale'), /x lateral[\s\S]*\d+ cm/);
    assert.ok(await page.locator('#gait-key-poses figure[data-event]').count() >= 4, 'no key poses inline');
    const [png] = await Promise.all([page.waitForEvent('download'), page.click('#gait-png')]);
    const bytes = fs.readFileSync(await png.path());
    assert.equal(bytes.subarray(1, 4).toString(), 'PNG');
    assert.ok(bytes.length > 5000, `a tiny PNG (${bytes.length} bytes)`);
    // One cycle as an animated GIF: its header, a frame per step, and its images decode in the page.
    const [gif] = await Promise.all([page.waitForEvent('download'), page.click('#gait-gif')]);
    const anim = fs.readFileSync(await gif.path());
    assert.equal(anim.subarray(0, 6).toString(), 'GIF89a');
    assert.equal(anim[anim.length - 1], 0x3b, 'no GIF trailer');
    let controls = 0;  // graphic control extensions: one per frame (40 frames of the 100-frame cycle)
    for (let i = 0; i + 2 < anim.length; i++) if (anim[i] === 0x21 && anim[i + 1] === 0xf9 && anim[i + 2] === 4) controls++;
    assert.ok(controls >= 40, `${controls} frames in the GIF`);
    const size = await page.evaluate(async (b64) => {
      const img = new Image();
      img.src = `data:image/gif;base64,${b64}`;
      await img.decode();
      return [img.width, img.height];
    }, anim.toString('base64'));
    assert.ok(size[0] >= 200 && size[1] >= 100, `GIF of ${size}`);
    assert.equal(await page.getAttribute('#gait-play', 'aria-pressed'), 'false', 'the GIF export left the viewer playing');
    // Footprints appear as the body advances: more prints later in the cycles.
    const prints = async () => Number((await page.textContent('#gait-frame')).match(/(\d+) prints/)[1]);
    await page.click('#gait-restart');
    const early = await prints();
    await page.selectOption('#gait-speed', '2');
    await page.click('#gait-play');
    await page.waitForFunction(() => /cycle 3 \//.test(document.querySelector('#gait-frame')?.textContent), null, { timeout: 15000 });
    await page.click('#gait-play');
    assert.ok((await prints()) > early, 'no new prints appeared over the cycles');
    // Scrub with the keyboard, jump to an event, change the view.
    await page.focus('#gait-scrub');
    await page.keyboard.press('End');
    assert.match(await page.textContent('#gait-frame'), /frame 100 \/ 100/);
    await page.click('#gait-markers .marker[data-event="RLU"]');
    await page.click('#gait-view-top');
    assert.equal(await page.getAttribute('#gait-view-top', 'aria-pressed'), 'true');
    await animationFrames(2);
    await shot('gait-viewer-top');
    // The frame and the view are in the URL: a reload (or a shared link) opens them again.
    await page.waitForFunction(() => /\/gait\?frame=\d+&view=top$/.test(location.hash));
    const shared = await page.evaluate(() => location.hash);
    const sharedFrame = Number(shared.match(/frame=(\d+)/)[1]);
    await page.reload();
    await page.waitForFunction((f) => document.querySelector('#gait-frame')?.dataset.frame === String(f), sharedFrame);
    assert.equal(await page.getAttribute('#gait-view-top', 'aria-pressed'), 'true');
    await page.focus('#gait-canvas-box');
    const f0 = Number(await page.getAttribute('#gait-frame', 'data-frame'));
    await page.keyboard.press('ArrowRight');
    assert.equal(Number(await page.getAttribute('#gait-frame', 'data-frame')), f0 + 1);
  });

  journey('shows the space viewer, and a bad sample limit shows the field message', [refused(400)], async () => {
    await go(`#/jobs/${formJobId}/space`);
    await page.waitForFunction(() => Number(document.querySelector('#space-status')?.dataset.shown || 0) > 0, null, { timeout: 30000 });
    const status = await page.textContent('#space-status');
    assert.match(status, /Showing 20,000 of [\d,]+ explored samples: [\d,]+ kept/);
    await canvasDrawn('#space-canvas');
    const stats = await canvasStats('#space-canvas');
    assert.ok(stats.differ > 0.01 && stats.colours > 4, `the space canvas looks blank: ${JSON.stringify(stats)}`);
    assert.match(await page.textContent('#space-scale'), /x lateral[\s\S]*cm/);
    await shot('space-viewer');
    await page.uncheck('#space-show-pruned');
    await page.check('#space-show-boxes');
    await page.click('#space-view-top');
    await page.waitForFunction(() => /\/space\?view=top$/.test(location.hash));
    await animationFrames(2);
    await shot('space-viewer-kept-boxes');
    await page.fill('#space-limit', '250000');
    await page.click('#space-reload');
    await page.waitForFunction(() => document.querySelector('#space-limit-error')?.textContent.length > 0);
    assert.match(await page.textContent('#space-limit-error'), /must be an integer in \[1, 200000\]/);
    assert.equal(await page.getAttribute('#space-limit', 'aria-invalid'), 'true');
    await page.fill('#space-limit', '3000');
    await page.click('#space-reload');
    await page.waitForFunction(() => document.querySelector('#space-status')?.dataset.shown === '3000');
    assert.equal(await page.getAttribute('#space-limit', 'aria-invalid'), null);
  });

  journey('shows the convergence plot, the observables table and the trackway', [], async () => {
    await go(`#/jobs/${formJobId}/plots`);
    await page.waitForSelector('#convergence-plot canvas');
    const series = await page.$$eval('#convergence-plot .u-legend .u-series', (s) => s.map((x) => x.textContent));
    assert.ok(series.some((s) => /best/.test(s)) && series.some((s) => /mean/.test(s)), String(series));
    assert.ok(await page.locator('#observables-table tr[data-observable="pitch"]').count() === 1);
    assert.ok(await page.locator('#observables-table tr[data-fdof]').count() >= 3);
    assert.ok(await page.locator('#trackway ellipse.print.right').count() >= 2);
    assert.ok(await page.locator('#trackway ellipse.print.left').count() >= 2);
    assert.match(await page.textContent('#trackway-numbers'), /stride[\s\S]*cm[\s\S]*gauge/);
    // The FDOF error term has its row: the terms add up to the total.
    assert.equal(await page.locator('#observables-table tr[data-observable="fdof"]').count(), 1);
    assertTermsAddUp(await termsOf('observables-table'), 'biped');
    // Time series over the cycle with stance shaded, on axes with units.
    await page.waitForSelector('#series-body-angles polyline.series');
    assert.equal(await page.locator('#series-body-angles polyline.series').count(), 3, 'pitch, yaw and roll');
    assert.equal(await page.locator('#series-displacement polyline.series').count(), 2, 'vertical and lateral');
    assert.ok(await page.locator('#series-body-angles rect.stance').count() >= 1, 'no stance shading');
    assert.match(await page.textContent('#series-body-angles svg'), /stride fraction[\s\S]*\(deg\)/);
    assert.match(await page.textContent('#series-displacement svg'), /\(cm\)/);
    const fdofs = await page.locator('#observables-table tr[data-fdof]').count();
    assert.equal(await page.locator('#series-fdof-values polyline.series').count(), fdofs, 'one value line per FDOF');
    assert.ok(await page.locator('#series-fdof-deg polyline.series').count() >= 1, 'no FDOF angles');
    await page.selectOption('#series-limb', 'left');
    await page.waitForFunction(() => /^left/.test(document.querySelector('#series-fdof-values h3')?.textContent));
    await shot('plots', { fullPage: true });
  });

  journey('lists every export for download', [], async () => {
    await go(`#/jobs/${formJobId}/downloads`);
    await page.waitForSelector('#downloads a');
    const links = await page.$$eval('#downloads a', (a) => a.map((x) => x.getAttribute('href')));
    const result = await api('GET', `/v1/jobs/${formJobId}/result`);
    assert.equal(links.length, result.exports.length + 1);
    for (const name of ['animation.json', 'animation.csv', 'animation.bvh', 'trackway.svg']) {
      assert.ok(links.some((l) => l.endsWith(`/${name}`)), `no link to ${name}`);
    }
    for (const l of links) assert.equal((await fetch(`${base}${l}`)).status, 200, l);
    await shot('downloads');
  });

  journey('shows the provenance, the methods paragraph with a copy button, and reproduces a job bit for bit', [], async () => {
    await go(`#/jobs/${smallJobId}/summary`);
    await page.waitForSelector('#provenance', { state: 'attached' });
    assert.equal(await page.$eval('#provenance', (d) => d.open), false, 'collapsed by default');
    await page.click('#provenance summary');
    const p = (await api('GET', `/v1/jobs/${smallJobId}/result`)).provenance;
    const text = await page.textContent('#provenance');
    for (const v of [p.resolved_spec_sha256, p.model.sha256, p.engine_version, p.started_at]) assert.ok(text.includes(v), v);
    assert.equal(await page.locator('#provenance-stages tbody tr').count(), p.stages.length);
    assert.deepEqual(JSON.parse(await page.textContent('#resolved-spec')), JSON.parse(p.resolved_spec_json));
    await page.click('#show-methods');
    await page.waitForSelector('#methods-text');
    const methods = await api('GET', `/v1/jobs/${smallJobId}/methods`);
    assert.equal(await page.textContent('#methods-text'), methods.text);
    assert.equal(await page.textContent('#methods-bibtex'), methods.bibtex);
    await context.grantPermissions(['clipboard-read', 'clipboard-write'], { origin: base });
    await page.click('#copy-methods');
    await page.waitForFunction(() => /Cop/.test(document.querySelector('#methods-copied')?.textContent));
    assert.equal(await page.evaluate(() => navigator.clipboard.readText()), `${methods.text}\n\n${methods.bibtex}`);
    await shot('provenance');
    // Reproduce (the token is in the session since the form journey): the new job's page has the verdict.
    await page.click('#reproduce-job');
    await page.waitForURL((u) => /#\/jobs\/[0-9a-f]{16}$/.test(u.toString()) && !u.toString().endsWith(smallJobId));
    const again = page.url().split('/').pop();
    await waitJob(again, ['SUCCEEDED']);
    await page.waitForSelector('#reproduction', { state: 'attached' });
    assert.match(await page.textContent('#reproduction'), new RegExp(`Bit-identical to job ${smallJobId}`));
    await shot('reproduction');
  });

  journey('plots a study table (M with SD error bars, one panel per metric) and downloads it as CSV', [], async () => {
    const fixture = path.join(here, 'fixtures', 'study_table.json');
    const table = JSON.parse(fs.readFileSync(fixture, 'utf8'));
    await go('#/study');
    await page.setInputFiles('#study-file', fixture);
    await page.waitForSelector('#study-panels .panel');
    const metrics = Object.keys(table.rows[0].metrics);
    assert.deepEqual(await page.$$eval('#study-panels .panel', (p) => p.map((x) => x.dataset.metric)), metrics);
    assert.equal(await page.locator('#study-panels line.errbar').count(), metrics.length * table.rows.length);
    assert.equal(await page.locator('#study-panels circle.mean').count(), metrics.length * table.rows.length);
    // The error bar of the first point spans M +- SD in the panel's scale: longer SD, longer bar.
    const bars = await page.$$eval('.panel[data-metric="fitness"] line.errbar', (l) => l.map((x) => Math.abs(x.y2.baseVal.value - x.y1.baseVal.value)));
    assert.ok(bars[0] > bars[3], `SD 6.3 should draw a longer bar than SD 1.5: ${bars}`);
    await shot('study-plot');
    const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#study-csv')]);
    const csv = fs.readFileSync(await dl.path(), 'utf8').trim().split('\n');
    assert.equal(csv[0], 'ga.tournament_probability,n,fitness_mean,fitness_sd,error_terms.pitch_mean,error_terms.pitch_sd,observables.yaw_deg_mean,observables.yaw_deg_sd');
    assert.equal(csv.length, 1 + table.rows.length);
    assert.equal(csv[1], '0,10,41.2,6.3,12.5,2.1,7.9,1.4');
    // A table that is not a study says why.
    await page.fill('#study-text', '{"rows": [{"point": {}, "metrics": {}}]}');
    await page.click('#study-show');
    assert.match(await page.textContent('#study-error'), /study table: no swept field/);
  });

  journey('shows the optimum the GA is measured against, its gap to it and the optimum\'s time in the gait summary', [], async () => {
    await waitJob(smallJobId, ['SUCCEEDED']);
    const g = (await api('GET', `/v1/jobs/${smallJobId}/result`)).gait;
    assert.ok(g.optimum_fitness > 0 && !g.optimum_is_bound && g.optimum_seconds > 0, JSON.stringify(g).slice(0, 400));
    await go(`#/jobs/${smallJobId}`);
    await page.waitForSelector('#gait-optimum');
    const optimum = await page.textContent('#gait-optimum');
    const shown = Number(optimum.match(/^[\d.e+-]+/)[0]);
    assert.ok(Math.abs(shown - g.optimum_fitness) <= 0.01 * g.optimum_fitness, `${optimum} is not the optimum ${g.optimum_fitness}`);
    assert.match(optimum, /fitness: the best over every candidate/);
    assert.match(await page.textContent('#gait-optimum-seconds'), /found in [\d.e+-]+ s$/);
    const gap = await page.textContent('#gait-gap');
    if (g.optimality_gap === 0) {
      assert.match(gap, /the gait is the optimum/);
    } else {
      const pct = Number(gap.match(/= ([\d.]+) % below the optimum$/)?.[1]);
      assert.ok(Math.abs(pct - 100 * g.optimality_gap_relative) < 0.006, `${gap} against ${g.optimality_gap_relative}`);
    }
    assert.equal(await page.textContent('#gait-search'), `GA, all ${Number(g.iterations_run).toLocaleString('en-US')} iterations`);
    await page.locator('#gait-summary').scrollIntoViewIfNeeded();
    await shot('gait-optimum');
  });

  journey('a study table with the optimum: its fitness spread, optimum and gap per point, with units', [], async () => {
    const fixture = path.join(here, 'fixtures', 'study_optimum.json');
    const table = JSON.parse(fs.readFileSync(fixture, 'utf8'));
    await go('#/study');
    await page.setInputFiles('#study-file', fixture);
    await page.waitForSelector('#study-optimum tbody tr');
    assert.deepEqual(await page.$$eval('#study-optimum thead th', (t) => t.map((x) => x.textContent)),
      ['quad.ipsilateral_phase', 'n', 'best fitness', 'optimum fitness', 'gap (fitness)', 'gap (% of the optimum)']);
    assert.equal(await page.locator('#study-optimum tbody tr').count(), table.rows.length);
    // Each cell is M +- SD [min, max] of its metric (the relative gap in per cent).
    const numbers = (t) => (t.match(/-?[\d.]+(e[+-]?\d+)?/g) || []).map(Number);
    for (const [i, row] of table.rows.entries()) {
      for (const [metric, scale] of [['fitness', 1], ['optimality_gap', 1], ['optimality_gap_relative', 100]]) {
        const cell = await page.textContent(`#study-optimum tbody tr:nth-child(${i + 1}) td[data-metric="${metric}"]`);
        const m = row.metrics[metric];
        const want = [m.mean, m.sd, m.min, m.max].map((x) => scale * x);
        const got = numbers(cell);
        assert.equal(got.length, 4, `${metric}: ${cell}`);
        got.forEach((x, k) => assert.ok(Math.abs(x - want[k]) <= 0.006 * Math.abs(want[k]) + 1e-12, `${metric} row ${i}: ${cell} against ${want}`));
        if (scale === 100) assert.match(cell, /^[\d.]+ % \u00b1 [\d.]+ % \[[\d.]+ %, [\d.]+ %\]$/);
      }
    }
    // The panels name the optimum metrics in words.
    const titles = await page.$$eval('#study-panels .panel h3', (t) => t.map((x) => x.textContent));
    assert.deepEqual(titles, ['fitness', 'optimum fitness (exact, or a proven bound)', 'optimality gap (fitness below the optimum)',
      'relative optimality gap (fraction of the optimum)']);
    await page.locator('#study-optimum').scrollIntoViewIfNeeded();
    await shot('study-optimum');
    // A table without the optimum metrics has no such table.
    await page.setInputFiles('#study-file', path.join(here, 'fixtures', 'study_table.json'));
    await page.waitForFunction(() => document.querySelectorAll('#study-panels .panel').length === 3);
    assert.equal(await page.locator('#study-optimum').count(), 0);
  });

  journey('shows the field message from the server for invalid input', [refused(400)], async () => {
    await go('#/submit');
    await page.selectOption('#f-model', 'tyrannosaurus');
    await page.fill('#f-explore-angular_resolution_deg', '0');
    await page.fill('#f-ga-population', '1');
    await page.click('#submit-job');
    await page.waitForSelector('#submit-errors .error-box');
    const res = await page.textContent('#f-explore-angular_resolution_deg-error');
    assert.ok(res.length > 0, 'no message next to the angular resolution');
    assert.equal(await page.getAttribute('#f-explore-angular_resolution_deg', 'aria-invalid'), 'true');
    // The message is the server's own for that field.
    const direct = await fetch(`${base}/v1/jobs`, { method: 'POST', headers: { Authorization: `Bearer ${TOKEN}` },
      body: JSON.stringify({ model: 'tyrannosaurus', explore: { angular_resolution_deg: 0 } }) }).then((r) => r.json());
    const v = direct.error.field_violations.find((x) => x.field === 'explore.angular_resolution_deg');
    assert.ok(v, JSON.stringify(direct));
    assert.ok(res.includes(v.description), `'${res}' does not show '${v.description}'`);
    assert.match(await page.textContent('#f-ga-population-error'), /./, 'no message next to the population');
    await shot('submit-invalid');
    // A wrong type is refused by the server's JSON parser, also against its field.
    await page.fill('#f-explore-angular_resolution_deg', '');
    await page.fill('#f-ga-population', '');
    await page.fill('#f-ga-crossover', 'lots');
    await page.click('#submit-job');
    await page.waitForFunction(() => document.querySelector('#f-ga-crossover-error')?.textContent.length > 0);
    assert.equal(await page.textContent('#f-explore-angular_resolution_deg-error'), '', 'a stale message stayed');
    assert.match(page.url(), /#\/submit$/, 'an invalid job must not navigate away');
  });

  journey('resets the submit form to a biped job with its defaults, and submits after the reset', [refused(400)], async () => {
    await go('#/submit');
    await page.waitForFunction(() => document.querySelectorAll('#f-model option').length > 0);
    const initial = JSON.parse(await page.textContent('#spec-preview'));
    await page.check('#kind-quad');
    await page.selectOption('#f-model', 'dog');
    await page.fill('#f-quad-ipsilateral_phase', '0.3');
    await page.fill('#f-ga-population', '5');
    assert.equal(JSON.parse(await page.textContent('#spec-preview')).quad.ipsilateral_phase, 0.3);
    await page.click('#submit-form button[type="reset"]');
    // The form is back where it started: a biped job, the first model, an empty spec.
    await page.waitForFunction(() => document.querySelector('#kind-biped')?.checked, null, { timeout: 5000 });
    await page.waitForFunction((want) => document.querySelector('#spec-preview')?.textContent === want,
      JSON.stringify(initial, null, 2), { timeout: 5000 });
    assert.equal(await page.isHidden('#quad-section'), true);
    assert.equal(await page.inputValue('#f-model'), initial.model);
    assert.equal(await page.inputValue('#f-ga-population'), '');
    // The preview follows the form again, and Submit reaches the server (which names the bad field).
    await page.fill('#f-ga-population', '1');
    assert.deepEqual(JSON.parse(await page.textContent('#spec-preview')).ga, { population: 1 });
    await page.click('#submit-job');
    await page.waitForFunction(() => document.querySelector('#f-ga-population-error')?.textContent.length > 0, null, { timeout: 5000 });
    assert.match(await page.textContent('#submit-errors'), /INVALID_ARGUMENT/);
    assert.match(page.url(), /#\/submit$/);
  });

  journey('submits every field of the form for each job kind, and the server accepts each', [], async () => {
    // A value the server accepts for a form field: its numeric default, else
    // the middle of its range (params.js shows both to the user); for a
    // select, the last option the form offers for the job kind.
    const { BIPED_SECTIONS, QUAD_SECTION } = await import(pathToFileURL(path.join(webDir, 'src/params.js')));
    const offered = (id) => page.$eval(id, (s) => [...s.options].filter((o) => o.value && !o.disabled).map((o) => o.value));
    const valueFor = async (f, id) => {
      if (f.type === 'select') return (await offered(id)).pop();
      if (f.type === 'bool') return 'true';
      if (Number.isFinite(Number(f.def))) return f.def;
      const m = f.range.match(/^[[(]\s*(-?[\d.]+),\s*(-?[\d.]+)\s*[\])]$/);
      assert.ok(m, `${f.name}: no numeric default and no range to pick a value from`);
      const mid = (Number(m[1]) + Number(m[2])) / 2;
      return String(f.type === 'int' ? Math.round(mid) : mid);
    };
    const kinds = { biped: BIPED_SECTIONS, quad: [QUAD_SECTION, ...BIPED_SECTIONS], study: BIPED_SECTIONS };
    for (const [kind, sections] of Object.entries(kinds)) {
      await go('#/submit');
      await page.waitForFunction(() => document.querySelectorAll('#f-model option').length > 0);
      await page.check(`#kind-${kind}`);
      await page.selectOption('#f-model', kind === 'quad' ? 'dog' : 'tyrannosaurus');
      if (kind !== 'quad') await page.selectOption('#f-limb', 'hind');
      await page.fill('#f-priority', '1');
      const filled = [];
      for (const s of sections) {
        for (const f of s.fields) {
          const id = `#f-${`${s.key}.${f.name}`.replace(/\./g, '-')}`;
          assert.equal(await page.isVisible(id), true, `${kind}: ${id} is not on the form`);
          const v = await valueFor(f, id);
          if (f.type === 'select' || f.type === 'bool') await page.selectOption(id, v);
          else await page.fill(id, v);
          filled.push(`${s.key}.${f.name}`);
        }
      }
      // The exact optimum is offered for every kind (quadrupeds: core/exact_quad.h).
      assert.ok((await offered('#f-ga-optimizer')).includes('exact'), `${kind}: ga.optimizer offers ${await offered('#f-ga-optimizer')}`);
      if (kind === 'study') {
        await page.fill('#f-sweep-values', '0.5, 0.9');
        await page.fill('#f-repeats', '1');
      }
      // Every field is in the spec that is sent.
      const preview = JSON.parse(await page.textContent('#spec-preview'));
      const spec = kind === 'study' ? preview.base : preview;
      for (const p of filled) {
        assert.notEqual(p.split('.').reduce((o, k) => (o === undefined ? o : o[k]), spec), undefined, `${kind}: ${p} is not in the spec`);
      }
      await page.click('#submit-job');
      await page.waitForFunction(() => /^#\/jobs\/[0-9a-f]{16}$/.test(location.hash) || document.querySelector('#submit-errors .error-box'));
      const refusal = await page.$eval('#submit-errors', (e) => e.textContent).catch(() => '');
      assert.match(page.url(), /#\/jobs\/[0-9a-f]{16}$/, `the server refused the ${kind} form: ${refusal}`);
      const id = page.url().split('/').pop();
      longJobs.add(id);
      await api('POST', `/v1/jobs/${id}:cancel`).catch(() => {});
      const job = await waitJob(id, ['CANCELLED', 'FAILED', 'SUCCEEDED']);
      assert.equal(job.priority, 1);
      if (kind === 'quad') assert.ok(job.spec.quad && job.spec.quad.hind && job.spec.quad.fore, JSON.stringify(job.spec));
      if (kind === 'study') assert.equal(job.spec.sweep[0].values.length, 2);
    }
  });

  journey('shows a running job\'s stages so far, and cancels it from its detail page', [], async () => {
    const id = await submitLong(LONG);
    await waitJob(id, ['RUNNING']);
    await go(`#/jobs/${id}`);
    await page.waitForSelector('#cancel-job');
    await page.waitForFunction(() => document.querySelector('#job-state')?.textContent === 'RUNNING');
    // The stages as far as the job got: the running one with its progress.
    await page.waitForSelector('#stages-table tr[data-stage="find_path"][data-status="running"]', { timeout: 10000 });
    assert.match(await page.textContent('#stages-table tr[data-stage="find_path"]'), /running \(job \d+%\)/);
    // The finished stages with their times, as the server reports them while the job runs.
    const running = await api('GET', `/v1/jobs/${id}`);
    assert.deepEqual(running.stages.map((x) => x.stage), ['explore', 'organize'], JSON.stringify(running.stages));
    await page.waitForSelector('#stages-table tr[data-stage="explore"][data-status="done"]');
    await page.waitForSelector('#stages-table tr[data-stage="organize"][data-status="done"]');
    assert.match(await page.textContent('#stages-table tr[data-stage="explore"]'), /\d+(\.\d+)? (ms|s)/);
    assert.match(await page.textContent('#stages-table tfoot'), /so far/);
    await shot('job-running');
    await page.click('#cancel-job');
    await page.waitForFunction(() => document.querySelector('#job-state')?.textContent === 'CANCELLED', null, { timeout: 10000 });
    assert.equal((await api('GET', `/v1/jobs/${id}`)).state, 'CANCELLED');
    assert.equal(await page.locator('#cancel-job').count(), 0);
    await shot('job-cancelled');
  });

  journey('recovers a job page across a server restart, and the header tells when the server is gone',
    [/ERR_CONNECTION_REFUSED|ERR_CONNECTION_RESET|ERR_EMPTY_RESPONSE/, refused(503)], async () => {
      const id = await submitLong({ ...LONG, ga: { population: 1000, iterations: 150000, seed: 7 } });
      await waitJob(id, ['RUNNING']);
      await go(`#/jobs/${id}`);
      await page.waitForFunction(() => document.querySelector('#job-state')?.textContent === 'RUNNING');
      await page.waitForFunction(() => /serving/.test(document.querySelector('#health')?.textContent));
      const port = new URL(base).port;
      await stopServer();
      // The header says so promptly, and the page keeps trying (the server is
      // started again whatever happens, for the journeys after this one).
      let gone = null;
      try {
        await page.waitForFunction(() => /unreachable|not serving/.test(document.querySelector('#health')?.textContent), null, { timeout: 5000 });
        await page.waitForFunction(() => /retrying/i.test(document.querySelector('#job-message')?.textContent), null, { timeout: 5000 });
        await shot('job-server-gone');
      } catch (e) {
        gone = e;
      }
      ({ proc: server } = await startServer(Number(port)));
      if (gone) throw gone;
      // The job runs again after the restart (it was interrupted, so requeued) and the page follows it to the end.
      await page.waitForFunction(() => document.querySelector('#job-state')?.textContent === 'SUCCEEDED', null, { timeout: 90000 });
      await page.waitForFunction(() => /server serving/.test(document.querySelector('#health')?.textContent), null, { timeout: 5000 });
      assert.equal((await page.textContent('#job-progress .ptext')).trim(), 'done');
      assert.equal((await page.textContent('#job-message')).trim(), '');
      assert.equal(await page.locator('#panel-summary').count(), 1);
      await page.waitForSelector('#stages-table tr[data-stage="animate"]');
      assert.equal(await page.locator('main .error-box').count(), 0);
    });

  journey('a job page left open while its job finishes shows one summary, the final one', [], async () => {
    const id = await submitLong({ ...LONG, ga: { population: 1000, iterations: 100000, seed: 8 } });
    await waitJob(id, ['RUNNING']);
    await go(`#/jobs/${id}`);
    await page.waitForFunction(() => document.querySelector('#job-state')?.textContent === 'RUNNING');
    await page.waitForSelector('#panel-summary #job-spec');
    await page.waitForFunction(() => document.querySelector('#job-state')?.textContent === 'SUCCEEDED', null, { timeout: 60000 });
    await page.waitForFunction(() => [...document.querySelectorAll('#panel-summary dt')].some((d) => d.textContent === 'Fitness'));
    assert.equal(await page.locator('#panel-summary').count(), 1);
    assert.equal(await page.locator('#job-spec').count(), 1);
    assert.equal(await page.locator('#stages-table').count(), 1);
    assert.equal(await page.locator('#stages-table tr[data-status="running"]').count(), 0);
  });

  journey('routes the skip link and job list URLs with filters', [], async () => {
    await page.goto('about:blank');  // a fresh page: the first Tab reaches the skip link
    await go('#/jobs');
    await page.waitForSelector('#jobs-body tr');
    // The skip link moves the focus to the content and keeps the view.
    await page.keyboard.press('Tab');
    assert.equal(await page.evaluate(() => document.activeElement.className), 'skip');
    await page.keyboard.press('Enter');
    await page.waitForFunction(() => document.activeElement.id === 'main');
    assert.equal(await page.textContent('main h1'), 'Jobs');
    assert.equal(await page.locator('#jobs-body tr').count() > 0, true);
    // A list URL with filters opens the list so filtered.
    await go('#/jobs?state=SUCCEEDED');
    await page.waitForSelector('#jobs-body tr', { timeout: 5000 });
    assert.equal(await page.inputValue('#filter-state'), 'SUCCEEDED');
    const states = await page.$$eval('#jobs-body tr td.state-cell', (t) => t.map((x) => x.textContent));
    assert.ok(states.length > 0 && states.every((x) => x === 'SUCCEEDED'), String(states));
    // Changing a filter changes the URL, so the view can be shared or reloaded.
    await page.selectOption('#filter-state', 'FAILED');
    await page.waitForFunction(() => /state=FAILED/.test(location.hash));
    await page.reload();
    await page.waitForSelector('#jobs-body tr');
    assert.equal(await page.inputValue('#filter-state'), 'FAILED');
    await page.waitForFunction(() => [...document.querySelectorAll('#jobs-body tr td.state-cell')].every((x) => x.textContent === 'FAILED'));
  });

  journey('offers only the tabs a job has: no gait or space for a study, no gait for an explore-only job', [], async () => {
    const study = (await api('POST', '/v1/jobs', {
      base: { ...SMALL, ga: { population: 200, iterations: 200 } },
      sweep: [{ field: 'ga.tournament_probability', values: [0.5, 0.9] }], repeats: 1,
    })).id;
    assert.equal((await waitJob(study, ['SUCCEEDED', 'FAILED', 'CANCELLED'], 90000)).state, 'SUCCEEDED');
    const tabs = async () => page.$$eval('[role="tab"]', (t) => t.map((x) => x.id));
    await go(`#/jobs/${study}`);
    await page.waitForSelector('#stages-table, #panel-summary p');
    await page.waitForSelector('#tab-plots');
    assert.deepEqual(await tabs(), ['tab-summary', 'tab-plots', 'tab-downloads']);
    await page.click('#tab-plots');
    await page.waitForSelector('#study-box .panel');
    await go(`#/jobs/${study}/gait`);  // a tab the job does not have: its summary
    await page.waitForSelector('#panel-summary #job-spec');
    assert.equal(await page.getAttribute('#tab-summary', 'aria-selected'), 'true');
    assert.equal(await page.locator('main .error-box').count(), 0);
    await shot('study-job');

    await go(`#/jobs/${exploreOnlyId}`);
    await page.waitForSelector('#tab-space');
    assert.deepEqual(await tabs(), ['tab-summary', 'tab-space', 'tab-downloads']);
    await page.click('#tab-space');
    await page.waitForFunction(() => Number(document.querySelector('#space-status')?.dataset.shown || 0) > 0, null, { timeout: 30000 });
    // Without a constrained space no sample is "pruned": all are drawn coloured by their own RMS.
    assert.doesNotMatch(await page.textContent('#space-status'), /pruned/);
    assert.doesNotMatch(await page.textContent('#space-legend'), /pruned/);
    assert.equal(await page.isHidden('#space-show-pruned'), true, 'a toggle for pruned samples without any');
    await page.waitForFunction(() => document.querySelector('#space-status')?.dataset.drawn === 'explored');
    const coloured = await page.evaluate(() => {
      const src = document.querySelector('#space-canvas');
      const c = document.createElement('canvas');
      c.width = src.width; c.height = src.height;
      const g = c.getContext('2d');
      g.drawImage(src, 0, 0);
      const d = g.getImageData(0, 0, c.width, c.height).data;
      let n = 0;
      for (let i = 0; i < d.length; i += 4) if (Math.max(d[i], d[i + 1], d[i + 2]) - Math.min(d[i], d[i + 1], d[i + 2]) > 60) n++;
      return n;
    });
    assert.ok(coloured > 200, `the explore-only space is drawn grey (${coloured} coloured pixels)`);
    assert.equal(await page.locator('main .error-box').count(), 0);
    await shot('space-explore-only');
  });

  journey('an empty sample limit means the default, and the page has an icon', [], async () => {
    await go(`#/jobs/${formJobId}/space`);
    await page.waitForFunction(() => Number(document.querySelector('#space-status')?.dataset.shown || 0) > 0, null, { timeout: 30000 });
    await page.fill('#space-limit', '3000');
    await page.click('#space-reload');
    await page.waitForFunction(() => document.querySelector('#space-status')?.dataset.shown === '3000');
    await page.fill('#space-limit', '');
    await page.click('#space-reload');
    await page.waitForFunction(() => document.querySelector('#space-status')?.dataset.shown === '20000'
      || document.querySelector('#space-limit-error')?.textContent.length > 0);
    assert.equal(await page.textContent('#space-limit-error'), '');
    assert.equal(await page.getAttribute('#space-limit', 'aria-invalid'), null);
    // The icon the page names is served (and no request for /favicon.ico fails: see the journey's errors).
    const icon = await page.getAttribute('link[rel~="icon"]', 'href', { timeout: 2000 }).catch(() => null);
    assert.ok(icon, 'no <link rel="icon"> in the page');
    const res = await fetch(new URL(icon, base));
    assert.equal(res.status, 200, icon);
    assert.match(res.headers.get('content-type'), /^image\//);
  });

  journey('browses models and shows validation errors with their line numbers', [refused(400)], async () => {
    await go('#/models');
    await page.waitForSelector('#models-body tr');
    const names = await page.$$eval('#models-body tr', (r) => r.map((x) => x.dataset.model));
    for (const m of ['dog', 'reptile', 'apatosaurus', 'triceratops', 'tyrannosaurus']) assert.ok(names.includes(m), m);
    await page.click('#models-body tr[data-model="dog"] a');
    await page.waitForSelector('section[data-limb="Fore"] .fdof-table');
    assert.ok(await page.locator('section[data-limb="Hind"] .tree li').count() >= 3);
    assert.ok(await page.locator('section[data-limb="Hind"] .fdof-table tbody tr').count() >= 3);
    await shot('model-detail');
    await go('#/models');
    await page.fill('#model-text', 'name: "bad"\nhind {\n  colour: 1\n}\n');
    await page.click('#model-validate');
    await page.waitForSelector('#model-diagnostics .diagnostics li');
    assert.match(await page.textContent('#model-diagnostics'), /line 3/);
    assert.match(await page.textContent('#model-diagnostics'), /colour/);
    assert.equal(await page.locator('#model-listing div.bad').count(), 1);
    assert.match(await page.textContent('#model-listing div.bad'), /colour/);
    await shot('model-validate');
    // Upload of the same bad file is refused with a message (or not offered by this server yet).
    await page.click('#model-upload-btn');
    await page.waitForSelector('#model-diagnostics .error-box');
  });

  journey('shows the whole quadrupedal result: both gaits, the combined fitness, the trunk, manus prints, the fore space', [], async () => {
    const quad = { model: 'dog', explore: { angular_resolution_deg: 8 }, ga: { population: 150, iterations: 200, seed: 1 },
      animate: { frames_per_cycle: 60 }, quad: {} };
    const id = (await api('POST', '/v1/jobs', quad)).id;
    assert.equal((await waitJob(id, ['SUCCEEDED', 'FAILED', 'CANCELLED'], 240000)).state, 'SUCCEEDED');
    const result = await api('GET', `/v1/jobs/${id}/result`);
    await go(`#/jobs/${id}`);
    await page.waitForSelector('#gait-summary');
    assert.match(await page.textContent('#gait-summary'), /Combined fitness[\s\S]*hind[\s\S]*fore error[\s\S]*Fore gait fitness/);
    // The combined fitness against the quadrupedal optimum (exact, or a proven bound beyond the search's limit).
    const g = result.gait;
    assert.ok(g.optimum_fitness >= g.fitness && g.optimum_fitness > 0, JSON.stringify(g).slice(0, 400));
    assert.match(await page.textContent('#gait-summary'), g.optimum_is_bound ? /Optimum \(upper bound\)[\s\S]*below the bound/
      : /Optimum[\s\S]*best over every candidate[\s\S]*Optimality gap/);
    await page.click('#tab-plots');
    await page.waitForSelector('#combined-fitness');
    // The combined fitness explained from the two totals: 1 / (1 + e_hind + e_fore).
    const eh = Number(await page.textContent('#combined-fitness .e-hind'));
    const ef = Number(await page.textContent('#combined-fitness .e-fore'));
    const f = Number(await page.textContent('#combined-fitness .fitness'));
    assert.ok(Math.abs(1 / (1 + eh + ef) - f) < 0.01 * f + 1e-4, `1 / (1 + ${eh} + ${ef}) is not ${f}`);
    assert.ok(Math.abs(ef - result.quad.fore_gait.error_terms.total) < 0.01 * ef + 1e-3);
    // Both gaits' observables, each with its FDOF term, adding up.
    assertTermsAddUp(await termsOf('observables-table'), 'hind');
    assertTermsAddUp(await termsOf('fore-observables-table'), 'fore');
    assert.equal(await page.locator('#fore-observables-table tr[data-fdof]').count(), result.quad.fore_gait.observables.fdof_excursions.length);
    // Trunk bending and the realised join.
    assert.match(await page.textContent('#trunk-table'), /dorsoventral bending[\s\S]*deg[\s\S]*mediolateral/);
    assert.equal(await page.locator('#trunk-join-table tr[data-join]').count(), 2);
    // Manus prints in the trackway, beside the pes prints.
    assert.ok(await page.locator('#trackway rect.print.manus').count() >= 2, 'no manus prints');
    assert.ok(await page.locator('#trackway ellipse.print').count() >= 2, 'no pes prints');
    // Time series for every limb of the quadruped.
    await page.waitForSelector('#series-fdof-values polyline.series');
    const limbs = await page.$$eval('#series-limb option', (o) => o.map((x) => x.value));
    assert.deepEqual([...limbs].sort(), ['fore_left', 'fore_right', 'hind_left', 'hind_right']);
    assert.ok(await page.locator('#series-fdof-values rect.stance').count() >= 1);
    await page.locator('#combined-fitness').scrollIntoViewIfNeeded();
    await shot('quad-plots');
    await page.locator('#time-series').scrollIntoViewIfNeeded();
    await shot('quad-time-series');
    // The fore space beside the hind one.
    await page.click('#tab-space');
    await page.waitForSelector('#space-fore img');
    await page.waitForFunction(() => document.querySelector('#space-fore img')?.naturalWidth > 0);
    await canvasDrawn('#space-canvas');
    // The gait viewer draws the quadruped's trunk and its key poses.
    await page.click('#tab-gait');
    await canvasDrawn('#gait-canvas');
    assert.ok(await page.locator('#gait-key-poses figure[data-event]').count() >= 4);
    await shot('quad-gait');
  });

  journey('opens a study and its children: child links, children hidden from the list, readable metrics, a point\'s repeats compared', [], async () => {
    const study = (await api('POST', '/v1/jobs', {
      base: { ...SMALL, ga: { population: 200, iterations: 200 } },
      sweep: [{ field: 'ga.tournament_probability', values: [0.5, 0.9] }], repeats: 2,
    })).id;
    assert.equal((await waitJob(study, ['SUCCEEDED', 'FAILED', 'CANCELLED'], 180000)).state, 'SUCCEEDED');
    const table = (await api('GET', `/v1/jobs/${study}/result`)).study;
    const children = table.rows.flatMap((r) => r.child_ids);
    assert.equal(children.length, 4);
    // The job list hides the children by default, and shows them on request.
    await go('#/jobs');
    await page.waitForSelector(`#jobs-body tr[data-id="${study}"]`);
    for (const c of children) assert.equal(await page.locator(`#jobs-body tr[data-id="${c}"]`).count(), 0, `child ${c} listed`);
    const hidden = Number((await page.textContent('#jobs-status')).match(/(\d+) study child jobs hidden/)?.[1]);
    assert.ok(hidden >= 4, `the list says ${hidden} children are hidden`);
    await page.check('#filter-children');
    await page.waitForSelector(`#jobs-body tr[data-id="${children[0]}"]`);
    assert.match(page.url(), /children=1/);
    await page.uncheck('#filter-children');
    await page.waitForFunction((c) => !document.querySelector(`#jobs-body tr[data-id="${c}"]`), children[0]);
    // The study's plots: metric names in words with units, y labels inside the panel.
    await go(`#/jobs/${study}/plots`);
    await page.waitForSelector('#study-box .panel');
    const titles = await page.$$eval('#study-panels .panel h3', (t) => t.map((x) => x.textContent));
    assert.ok(titles.includes('body yaw excursion (deg)'), titles.join(' | '));
    assert.ok(titles.includes('FDOF error term'), titles.join(' | '));
    assert.ok(!titles.some((t) => /observables\.|error_terms\./.test(t)), titles.join(' | '));
    const clipped = await page.$$eval('#study-panels svg', (svgs) => svgs.flatMap((svg) => {
      const box = svg.getBoundingClientRect();
      return [...svg.querySelectorAll('text.ylabel')].map((t) => t.getBoundingClientRect())
        .filter((r) => r.top < box.top - 0.5 || r.bottom > box.bottom + 0.5 || r.left < box.left - 0.5).map((r) => JSON.stringify(r.toJSON()));
    }));
    assert.deepEqual(clipped, [], 'y labels clipped');
    // Links to the child jobs; a child links back to its study.
    assert.equal(await page.locator('#study-children a.child-link').count(), 4);
    await shot('study-job', { fullPage: true });
    await page.click(`#study-children a.child-link[href="#/jobs/${children[0]}"]`);
    await page.waitForSelector('#parent-link');
    assert.equal(await page.getAttribute('#parent-link', 'href'), `#/jobs/${study}/plots`);
    await page.waitForFunction(() => document.querySelector('#job-state')?.textContent === 'SUCCEEDED');
    // A sweep point's repeats, side by side.
    await go(`#/jobs/${study}/plots`);
    await page.click('#study-children tr[data-point="0"] a.compare-repeats');
    await page.waitForSelector('#compare-table tbody tr[data-measure]');
    assert.equal(await page.locator('#compare-table thead th a').count(), 2);
  });

  journey('compares two jobs side by side: observables, errors and overlaid key poses', [], async () => {
    await go('#/jobs?page_size=100');
    await page.waitForSelector(`#jobs-body tr[data-id="${formJobId}"]`);
    assert.equal(await page.isDisabled('#compare-selected'), true);
    await page.check(`#jobs-body tr[data-id="${formJobId}"] input.select-job`);
    await page.check(`#jobs-body tr[data-id="${smallJobId}"] input.select-job`);
    assert.equal(await page.isDisabled('#compare-selected'), false);
    await page.click('#compare-selected');
    await page.waitForURL(/#\/compare\?ids=/);
    await page.waitForSelector('#compare-table tbody tr[data-measure]');
    const heads = await page.$$eval('#compare-table thead th a', (a) => a.map((x) => x.getAttribute('href')));
    assert.deepEqual(heads, [`#/jobs/${formJobId}`, `#/jobs/${smallJobId}`]);
    const [a, b] = await Promise.all([formJobId, smallJobId].map((id) => api('GET', `/v1/jobs/${id}/result`)));
    const cells = async (m) => page.$$eval(`#compare-table tr[data-measure="${m}"] td.num`, (t) => t.map((x) => Number(x.textContent.replace(/,/g, ''))));
    const fit = await cells('fitness (combined for a quadruped)');
    assert.ok(Math.abs(fit[0] - a.gait.fitness) < 1e-3 * a.gait.fitness + 1e-6 && Math.abs(fit[1] - b.gait.fitness) < 1e-3 * b.gait.fitness + 1e-6, String(fit));
    for (const m of ['FDOF error term', 'total error', 'body yaw excursion']) assert.equal((await cells(m)).length, 2, m);
    // Different seeds and GA settings: the fitness row is marked as differing.
    assert.equal(await page.getAttribute('#compare-table tr[data-measure="fitness (combined for a quadruped)"]', 'data-differ'), '1');
    // Key poses of both jobs overlaid in each event's panel.
    await page.waitForSelector('#compare-key-poses figure[data-event]');
    const perPanel = await page.$$eval('#compare-key-poses figure[data-event]', (f) => f.map((x) => x.querySelectorAll('polyline').length));
    assert.ok(perPanel.length >= 4 && perPanel.every((n) => n >= 4), `not two jobs' limbs in every panel: ${perPanel}`);
    await shot('compare', { fullPage: true });
  });

  journey('shares a page of the job list by URL, and clones a job into the submit form', [], async () => {
    await go('#/jobs?page_size=5&children=1');
    await page.waitForFunction(() => document.querySelectorAll('#jobs-body tr').length === 5);
    await page.click('#page-next');
    await page.waitForFunction(() => document.querySelector('#page-label')?.textContent === 'page 2');
    await page.waitForFunction(() => /page=2&page_token=/.test(location.hash));
    const second = await page.$$eval('#jobs-body tr', (r) => r.map((x) => x.dataset.id));
    await page.reload();
    await page.waitForFunction(() => document.querySelector('#page-label')?.textContent === 'page 2');
    await page.waitForFunction((n) => document.querySelectorAll('#jobs-body tr').length === n, second.length);
    assert.deepEqual(await page.$$eval('#jobs-body tr', (r) => r.map((x) => x.dataset.id)), second);
    await page.click('#page-prev');
    await page.waitForFunction(() => document.querySelector('#page-label')?.textContent === 'page 1');
    assert.doesNotMatch(page.url(), /[?&]page=/);
    // Clone: the job's spec in the form, ready to edit and submit.
    const job = await api('GET', `/v1/jobs/${smallJobId}`);
    await go(`#/jobs/${smallJobId}`);
    await page.click('#clone-job');
    await page.waitForSelector('#clone-note');
    assert.match(page.url(), new RegExp(`#/submit\\?from=${smallJobId}$`));
    // (int64 fields such as the seed are strings in the proto's JSON, numbers in the form)
    const numeric = (o) => JSON.parse(JSON.stringify(o), (k, v) => (typeof v === 'string' && /^\d+$/.test(v) ? Number(v) : v));
    // (the server's JSON prints the fields without presence at their defaults,
    // "limb": "" and "scale": []; the form leaves them out, which means the same)
    const set = (o) => JSON.parse(JSON.stringify(o), (k, v) => (v === '' || (Array.isArray(v) && !v.length) ? undefined : v));
    assert.deepEqual(JSON.parse(await page.textContent('#spec-preview')), numeric(set(job.spec)));
    assert.doesNotMatch(await page.textContent('#clone-note'), /left out/, 'a field of the spec is not on the form');
    assert.equal(await page.inputValue('#f-ga-population'), String(job.spec.ga.population));
    await page.fill('#f-ga-seed', '11');
    await page.evaluate(() => window.scrollTo(0, 0));
    await shot('clone');
    await page.click('#submit-job');
    await page.waitForURL(/#\/jobs\/[0-9a-f]{16}$/);
    const cloned = await api('GET', `/v1/jobs/${page.url().split('/').pop()}`);
    assert.deepEqual(numeric(cloned.spec), numeric({ ...job.spec, ga: { ...job.spec.ga, seed: 11 } }));
    await waitJob(cloned.id, ['SUCCEEDED', 'FAILED', 'CANCELLED']);
  });

  journey('works at a narrow width and by keyboard', [], async () => {
    await page.setViewportSize({ width: 390, height: 844 });
    const ready = { '#/jobs': '#jobs-body tr', '#/submit': '#f-model option' };
    for (const [hash, name] of [['#/jobs', 'narrow-jobs'], [`#/jobs/${formJobId}/gait`, 'narrow-gait'], ['#/submit', 'narrow-submit']]) {
      await go(hash);
      if (ready[hash]) await page.waitForSelector(ready[hash], { state: 'attached' });
      else await canvasDrawn('#gait-canvas');
      await animationFrames(2);
      const overflow = await page.evaluate(() => document.documentElement.scrollWidth - window.innerWidth);
      assert.ok(overflow <= 1, `${hash} overflows the narrow viewport by ${overflow}px`);
      await shot(name);
    }
    await page.setViewportSize({ width: 1280, height: 800 });
    // Tabs: arrow keys move between the job views.
    await go(`#/jobs/${formJobId}`);
    await page.waitForSelector('#stages-table');
    await page.focus('#tab-summary');
    await page.keyboard.press('ArrowRight');
    await page.waitForURL(/\/gait$/);
    assert.equal(await page.evaluate(() => document.activeElement.id), 'tab-gait');
    // Every input on the submit form has a label.
    await go('#/submit');
    await page.waitForFunction(() => document.querySelectorAll('#f-model option').length > 0);
    const unlabelled = await page.$$eval('input, select, textarea', (els) => els.filter((e) => e.type !== 'hidden' && !e.labels?.length && !e.getAttribute('aria-label')).map((e) => e.id));
    assert.deepEqual(unlabelled, []);
  });
});
