// End-to-end test of the motion page in Debian's Chromium (headless, software WebGL): `stride solve
// --whole-body` writes motion.html, the page is opened from file://, and the test fails on any console
// error or failed request, reads `window.strideViewer`, moves the slider to t = 0 and t = T/2, keeps both
// screenshots under target/viewer-artifacts/ and checks that the robot moved and that the page drew.
//
// Run alone: `npm --prefix viewer test` (after `cargo build`, or with STRIDE_BIN=path/to/stride).
// The TALOS URDF case reads ../shared/robots (next to the repository): it skips with the reason
// printed where that is absent, and fails there when STRIDE_REQUIRE_SHARED=1.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { execFileSync, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import { chromium } from 'playwright-core';

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
const artifacts = path.join(root, 'target', 'viewer-artifacts');
const stride = process.env.STRIDE_BIN ?? path.join(root, 'target', 'debug', 'stride');
const chromiumPath = process.env.CHROMIUM ?? '/usr/bin/chromium';
const required = !!process.env.STRIDE_REQUIRE_SHARED && process.env.STRIDE_REQUIRE_SHARED !== '0';
const talos = path.resolve(root, '../shared/robots/example-robot-data/robots/talos_data');

// Background-network flags: on a closed network chromium's own connections are refused (console
// errors); swiftshader gives WebGL without a GPU.
const CHROMIUM_ARGS = [
  '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
];

// Runs `stride solve` into target/viewer-artifacts/<name>; the exit code is returned, not thrown
// (the TALOS handrail run reports a self-collision, exit 1, and still writes its page).
function solve(name, args) {
  const out = path.join(artifacts, name);
  fs.rmSync(out, { recursive: true, force: true });
  const r = spawnSync(stride, ['solve', ...args, '--whole-body', '--quiet', '--no-compare', '--out', out],
    { encoding: 'utf8' });
  assert.ok(r.status === 0 || r.status === 1, `stride solve ${name}: exit ${r.status}\n${r.stderr}`);
  return { out, status: r.status };
}

// Opens a page and checks it: state, slider at t = 0 and T/2, screenshots, pixels.
async function checkPage(name, page_path, expect) {
  const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'stride-viewer-'));
  const context = await chromium.launchPersistentContext(userDataDir, {
    executablePath: chromiumPath, args: CHROMIUM_ARGS, headless: true, viewport: { width: 1100, height: 640 },
  });
  try {
    const page = context.pages()[0] ?? await context.newPage();
    const problems = [];
    page.on('console', (m) => { if (m.type() === 'error') problems.push(`console error: ${m.text()}`); });
    page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
    page.on('requestfailed', (r) => problems.push(`failed request: ${r.url().slice(0, 120)} ${r.failure()?.errorText}`));
    await page.goto(pathToFileURL(page_path).href);
    await page.waitForFunction(() => window.strideViewer?.ready === true, null, { timeout: 60_000 });
    const s = await page.evaluate(() => {
      const v = window.strideViewer;
      return { frames: v.frames, time: v.time, duration: v.duration, jointCount: v.jointCount, layers: v.layers };
    });
    assert.ok(s.frames > 10, `${name}: ${s.frames} frames`);
    assert.ok(s.duration > 0, `${name}: duration ${s.duration}`);
    assert.equal(s.time, 0, `${name}: the page starts at t = 0`);
    assert.equal(s.jointCount, expect.jointCount, `${name}: joint count`);
    const wanted = expect.robot ? ['robot', 'com', 'forces', 'surfaces', 'swings'] : ['com', 'forces', 'surfaces'];
    assert.deepEqual([...s.layers].sort(), [...wanted].sort(), `${name}: layers`);

    // The slider drives the time (as a user dragging it would).
    const shots = [];
    for (const [label, t] of [['t0', 0], ['half', s.duration / 2]]) {
      await page.$eval('#slider', (el, v) => { el.value = String(v); el.dispatchEvent(new Event('input')); }, t);
      const now = await page.evaluate(() => window.strideViewer.time);
      // The slider's step is 1 ms.
      assert.ok(Math.abs(now - t) <= 1e-3, `${name}: time ${now} after moving the slider to ${t}`);
      const file = path.join(artifacts, `${name}-${label}.png`);
      await page.locator('#stage canvas').screenshot({ path: file });
      // The whole page (view, controls and the side panel's plots) too.
      await page.screenshot({ path: path.join(artifacts, `${name}-${label}-page.png`) });
      // The pixels stay in the page (window.__shots): only their counts come back.
      shots.push(await page.evaluate(() => {
        const c = document.querySelector('#stage canvas');
        const o = document.createElement('canvas');
        o.width = c.width; o.height = c.height;
        const g = o.getContext('2d');
        g.drawImage(c, 0, 0);
        (window.__shots ??= []).push(g.getImageData(0, 0, c.width, c.height).data);
        return { width: c.width, height: c.height, box: window.strideViewer.screenBox('robot') };
      }));
    }
    const [a, b] = shots;
    // The robot's region: the union of its screen boxes at both times (the whole view without one:
    // the CoM and the force arrows move there).
    if (!expect.robot) {
      for (const shot of shots) shot.box = { x0: 0, y0: 0, x1: shot.width, y1: shot.height };
    }
    const box = {
      x0: Math.floor(Math.max(0, Math.min(a.box.x0, b.box.x0))), y0: Math.floor(Math.max(0, Math.min(a.box.y0, b.box.y0))),
      x1: Math.ceil(Math.min(a.width, Math.max(a.box.x1, b.box.x1))), y1: Math.ceil(Math.min(a.height, Math.max(a.box.y1, b.box.y1))),
    };
    assert.ok(box.x1 - box.x0 > 10 && box.y1 - box.y0 > 10, `${name}: robot box ${JSON.stringify(box)}`);
    const { drawn, changed, inBox } = await page.evaluate(({ box, width }) => {
      const [p, q] = window.__shots;
      // Colour distance (sum over RGB) above which two pixels differ: above antialiasing noise.
      const far = (i, r, g, b) => Math.abs(p[i] - r) + Math.abs(p[i + 1] - g) + Math.abs(p[i + 2] - b) > 30;
      let drawn = 0;
      // The background colour of the page (#f4f6f8).
      for (let i = 0; i < p.length; i += 4) if (far(i, 0xf4, 0xf6, 0xf8)) drawn++;
      let changed = 0, inBox = 0;
      for (let y = box.y0; y < box.y1; y++) {
        for (let x = box.x0; x < box.x1; x++) {
          const i = 4 * (y * width + x);
          inBox++;
          if (far(i, q[i], q[i + 1], q[i + 2])) changed++;
        }
      }
      return { drawn, changed, inBox };
    }, { box, width: a.width });
    const total = a.width * a.height;
    // More than the background: the floor, the surfaces and the robot cover most of the view.
    assert.ok(drawn > 0.2 * total, `${name}: only ${drawn} of ${total} pixels differ from the background`);
    // At T/2 the robot has moved on: a good part of its region differs (a still scene renders
    // the same pixels, so any change is motion; 5 % of the box asks for a visible one).
    if (expect.robot) {
      assert.ok(changed > 0.05 * inBox, `${name}: ${changed} of ${inBox} pixels changed in the robot's region`);
    } else {
      // The CoM ball, its shadow and the arrows: a few hundred pixels at least.
      assert.ok(changed > 200, `${name}: ${changed} pixels changed between t = 0 and T/2`);
    }
    assert.deepEqual(problems, [], `${name}: the page reported problems`);
    console.log(`# ${name}: ${s.frames} frames, ${s.duration.toFixed(2)} s, ${s.jointCount} joints, ` +
      `page ${(fs.statSync(page_path).size / 1e6).toFixed(2)} MB, ${drawn} of ${total} pixels drawn, ` +
      `${changed} of ${inBox} changed in the robot's region`);
  } finally {
    await context.close();
    fs.rmSync(userDataDir, { recursive: true, force: true });
  }
}

test('stride and chromium are there', () => {
  assert.ok(fs.existsSync(stride), `${stride} is absent: build it first (cargo build) or set STRIDE_BIN`);
  assert.ok(fs.existsSync(chromiumPath), `${chromiumPath} is absent: apt-get install chromium (.ci/setup)`);
  fs.mkdirSync(artifacts, { recursive: true });
});

test('built-in TALOS walk, force formulation', async () => {
  const { out, status } = solve('walk-builtin', ['walk', '--robot', 'talos', '--control', 'forces']);
  assert.equal(status, 0);
  const builtinJoints = JSON.parse(fs.readFileSync(path.join(out, 'wholebody.json'), 'utf8')).joints.length;
  await checkPage('walk-builtin', path.join(out, 'motion.html'), { jointCount: builtinJoints, robot: true });
  // A folder without wholebody.json (a solve without --whole-body, or an older one): `stride view`
  // writes a page with the contacts, the CoM and the forces.
  const plain = path.join(artifacts, 'walk-centroidal');
  fs.rmSync(plain, { recursive: true, force: true });
  fs.mkdirSync(plain, { recursive: true });
  for (const f of ['problem.json', 'solution.json']) fs.copyFileSync(path.join(out, f), path.join(plain, f));
  execFileSync(stride, ['view', plain]);
  await checkPage('walk-centroidal', path.join(plain, 'motion.html'), { jointCount: 0, robot: false });
});

test('the vendored three.js is the npm package of the lock file', () => {
  const pkg = path.join(root, 'viewer', 'node_modules', 'three');
  for (const [vendored, original] of [['three.core.min.js', 'build/three.core.min.js'],
    ['three.module.min.js', 'build/three.module.min.js'], ['OrbitControls.js', 'examples/jsm/controls/OrbitControls.js'],
    ['LICENSE', 'LICENSE']]) {
    assert.ok(fs.readFileSync(path.join(root, 'viewer', 'vendor', vendored)).equals(fs.readFileSync(path.join(pkg, original))),
      `viewer/vendor/${vendored} differs from three's ${original}`);
  }
});

test('TALOS URDF handrail climb, wrench formulation', async (t) => {
  const urdf = path.join(talos, 'robots', 'talos_reduced.urdf');
  if (!fs.existsSync(urdf)) {
    assert.ok(!required, `${urdf} is absent, but STRIDE_REQUIRE_SHARED is set`);
    t.skip(`${urdf} is absent`);
    return;
  }
  const { out, status } = solve('handrail-talos-urdf', ['stairs-handrail-15cm', '--urdf', urdf,
    '--srdf', path.join(talos, 'srdf', 'talos.srdf'), '--package-root', path.resolve(root, '../shared/robots')]);
  const page = path.join(out, 'motion.html');
  assert.ok(fs.existsSync(page), 'motion.html is written even when the whole-body run fails');
  const joints = JSON.parse(fs.readFileSync(path.join(out, 'wholebody.json'), 'utf8')).joints.length;
  assert.ok(fs.statSync(page).size < 10e6, 'TALOS with meshes stays under 10 MB');
  await checkPage('handrail-talos-urdf', page, { jointCount: joints, robot: true });
  // The page says what the exit code says.
  const html = fs.readFileSync(page, 'utf8');
  const verdict = JSON.parse(html.match(/<script type="application\/json" id="stride-scene">([\s\S]*?)<\/script>/)[1]).whole_body_verdict;
  if (status === 0) assert.equal(verdict, 'every task followed');
  else assert.notEqual(verdict, 'every task followed', `exit ${status} but the page says ${verdict}`);
  // `stride view` writes the page again from the folder (into another file: the first is kept).
  const again = path.join(out, 'motion-again.html');
  execFileSync(stride, ['view', out, '--urdf', urdf, '--srdf', path.join(talos, 'srdf', 'talos.srdf'),
    '--package-root', path.resolve(root, '../shared/robots'), '--out', again]);
  assert.equal(fs.readFileSync(again, 'utf8'), fs.readFileSync(page, 'utf8'));
});
