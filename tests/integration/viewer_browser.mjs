// viewer_browser.mjs: drives Debian's chromium through playwright-core against a running
// tetrapacsd (viewer_browser.sh starts it). Env: TP_URL, TP_TOKEN, TP_SERIES, TP_OUT (screenshots),
// TP_PLAYWRIGHT (the playwright-core directory). Fails on any console error or page error.
import { createRequire } from 'node:module';
import { writeFileSync } from 'node:fs';
import { inflateSync } from 'node:zlib';

const require = createRequire(import.meta.url);
const { chromium } = require(process.env.TP_PLAYWRIGHT);
const { TP_URL: URL, TP_TOKEN: TOKEN, TP_SERIES: SERIES, TP_OUT: OUT } = process.env;

function fail(msg) { console.error(`FAIL: ${msg}`); process.exitCode = 1; throw new Error(msg); }
function ok(msg) { console.log(`ok: ${msg}`); }

// PNG (8-bit RGB or RGBA, not interlaced: what chromium writes) -> {w, h, px: RGBA}
function decodePng(buf) {
  let p = 8, w = 0, h = 0, ct = 0;
  const idat = [];
  while (p < buf.length) {
    const len = buf.readUInt32BE(p), type = buf.toString('ascii', p + 4, p + 8), d = buf.subarray(p + 8, p + 8 + len);
    if (type === 'IHDR') { w = d.readUInt32BE(0); h = d.readUInt32BE(4); ct = d[9]; if (d[8] !== 8 || d[12]) fail('unexpected PNG'); }
    if (type === 'IDAT') idat.push(d);
    p += 12 + len;
  }
  const bpp = ct === 6 ? 4 : 3, raw = inflateSync(Buffer.concat(idat)), px = Buffer.alloc(w * h * 4), line = w * bpp;
  let prev = Buffer.alloc(line);
  for (let y = 0; y < h; y++) {
    const f = raw[y * (line + 1)], cur = Buffer.from(raw.subarray(y * (line + 1) + 1, (y + 1) * (line + 1)));
    for (let x = 0; x < line; x++) {
      const a = x >= bpp ? cur[x - bpp] : 0, b = prev[x], c = x >= bpp ? prev[x - bpp] : 0;
      const pa = Math.abs(b - c), pb = Math.abs(a - c), pc = Math.abs(a + b - 2 * c);
      const pr = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      cur[x] = (cur[x] + [0, a, b, (a + b) >> 1, pr][f]) & 255;
    }
    for (let x = 0; x < w; x++) {
      for (let k = 0; k < 3; k++) px[4 * (y * w + x) + k] = cur[x * bpp + k];
      px[4 * (y * w + x) + 3] = bpp === 4 ? cur[x * bpp + 3] : 255;
    }
    prev = cur;
  }
  return { w, h, px };
}

// distinct grey-ish and overlay-red pixels of a screenshot
function census(png) {
  let nonblack = 0, red = 0, distinct = new Set();
  for (let i = 0; i < png.w * png.h; i++) {
    const r = png.px[4 * i], g = png.px[4 * i + 1], b = png.px[4 * i + 2];
    if (r + g + b > 30) nonblack++;
    if (r > g + 50 && r > b + 50) red++; // label 1 blended red (255, 64, 64) at opacity 0.5
    if (distinct.size < 1000) distinct.add((r << 16) | (g << 8) | b);
  }
  return { n: png.w * png.h, nonblack, red, distinct: distinct.size };
}

async function shot(loc, name) {
  const path = `${OUT}/${name}.png`;
  const buf = await loc.screenshot({ path });
  console.log(`screenshot: ${path}`);
  return census(decodePng(buf));
}

const errors = [];
const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
         '--disable-component-update', '--no-first-run', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
});
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => errors.push(`page error: ${e.message}`));
  page.on('requestfailed', (r) => errors.push(`request failed: ${r.url()} ${r.failure() && r.failure().errorText}`));
  // every request the page makes goes to this server
  page.on('request', (r) => { if (!r.url().startsWith(URL) && !r.url().startsWith('data:')) errors.push(`request elsewhere: ${r.url()}`); });

  // sign in
  await page.goto(`${URL}/`);
  await page.waitForSelector('#token');
  await page.fill('#token', TOKEN);
  await page.click('#signin button');
  await page.waitForSelector('#studies tr.study');
  if (await page.evaluate(() => sessionStorage.getItem('tetrapacs-token')) !== TOKEN) fail('token not kept in sessionStorage');
  ok('signed in; study list shown');
  // search: a patient that is not there, then the CT's modality
  await page.fill('#search input[name=PatientName]', 'nobody-here*');
  await page.click('#search button');
  await page.waitForFunction(() => location.hash.includes('PatientName') && document.querySelectorAll('#studies tr.study').length === 0 && document.querySelector('#studies + p'));
  await page.fill('#search input[name=PatientName]', '');
  await page.fill('#search input[name=Modality]', 'CT');
  await page.click('#search button');
  await page.waitForFunction(() => location.hash.includes('Modality=CT') && document.querySelectorAll('#studies tr.study').length === 1);
  ok('search: no match for an unknown patient, one CT study by modality');
  await page.click('#studies tr.study a');
  await page.waitForSelector('#series tr.series .rs-ready');
  ok(`series list: ${await page.textContent('#series tr.series')}`);
  await page.click(`#series tr.series a[href="#/series/${SERIES}"]`);

  // slices with the mask
  const tSlice = Date.now();
  await page.waitForSelector('#slice', { timeout: 60000 });
  await page.waitForFunction(() => window.tpViewer.slice);
  ok(`volume and mask downloaded, parsed and drawn in ${((Date.now() - tSlice) / 1000).toFixed(1)} s`);
  const dim = await page.evaluate(() => window.tpViewer.slice.vol.dim);
  // the slice through the mask's largest cross-section
  const kBest = await page.evaluate(() => {
    const s = window.tpViewer.slice, d = s.vol.dim;
    let best = 0, bk = 0;
    for (let k = 0; k < d[2]; k++) { let n = 0; for (let q = 0; q < d[0] * d[1]; q++) if (s.mask.voxels[k * d[0] * d[1] + q]) n++; if (n > best) { best = n; bk = k; } }
    return bk;
  });
  const pos0 = await page.textContent('#slice-pos');
  await page.hover('#slice');
  await page.mouse.wheel(0, 100);
  await page.waitForFunction((p) => document.querySelector('#slice-pos').textContent !== p, pos0);
  const pos1 = await page.textContent('#slice-pos');
  await page.evaluate((k) => { const s = document.querySelector('#slice-k'); s.value = k; s.dispatchEvent(new Event('input')); }, kBest);
  const pos2 = await page.textContent('#slice-pos');
  if (pos0 === pos1 || !/mm/.test(pos2)) fail(`slice position did not move: ${pos0} | ${pos1} | ${pos2}`);
  ok(`scrolled: "${pos0}" -> "${pos1}" -> "${pos2}" (volume ${dim.join('x')})`);
  await page.click('button[data-preset="soft tissue"]');
  const c1 = await shot(page.locator('#slice'), 'slice-overlay');
  if (c1.nonblack < c1.n * 0.2 || c1.distinct < 50) fail(`slice screenshot looks blank: ${JSON.stringify(c1)}`);
  if (c1.red < 20) fail(`no overlay-coloured pixels on the slice: ${JSON.stringify(c1)}`);
  await page.evaluate(() => { const o = document.querySelector('#opacity'); o.value = 0; o.dispatchEvent(new Event('input')); });
  const c0 = await shot(page.locator('#slice'), 'slice-no-overlay');
  if (c0.red > c1.red / 10) fail(`opacity 0 still shows the overlay: ${c0.red} red pixels against ${c1.red}`);
  ok(`overlay: ${c1.red} overlay pixels at opacity 0.5, ${c0.red} at 0; ${c1.nonblack}/${c1.n} non-black`);
  await page.evaluate(() => { const o = document.querySelector('#opacity'); o.value = 50; o.dispatchEvent(new Event('input')); });
  // window/level: the bone preset changes the image, a drag changes W/L
  const wl0 = await page.textContent('#wl');
  const box = await page.locator('#slice').boundingBox();
  await page.mouse.move(box.x + 100, box.y + 100);
  await page.mouse.down();
  await page.mouse.move(box.x + 160, box.y + 130, { steps: 5 });
  await page.mouse.up();
  const wl1 = await page.textContent('#wl');
  if (wl0 === wl1) fail(`a drag did not change the window/level (${wl0})`);
  ok(`window/level drag: ${wl0} -> ${wl1}`);

  // a seed clicked on the slice: the voxel under the mouse at the mask's centre on this slice
  const target = await page.evaluate(() => {
    const s = window.tpViewer.slice, d = s.vol.dim;
    let si = 0, sj = 0, n = 0;
    for (let j = 0; j < d[1]; j++) for (let i = 0; i < d[0]; i++) if (s.label(i, j, s.k)) { si += i; sj += j; n++; }
    return { i: Math.round(si / n), j: Math.round(sj / n), k: s.k, w: d[0], h: d[1] };
  });
  await page.check('#seed-mode');
  const sb = await page.locator('#slice').boundingBox();
  await page.mouse.click(sb.x + ((target.i + 0.5) / target.w) * sb.width, sb.y + ((target.j + 0.5) / target.h) * sb.height);
  await page.waitForFunction(() => /ct-organ job \d+/.test(document.querySelector('#msg')?.textContent || ''));
  const seedMsg = await page.textContent('#msg');
  const seedJob = +seedMsg.match(/ct-organ job (\d+)/)[1];
  const sj = await (await fetch(`${URL}/api/v1/jobs/${seedJob}`, { headers: { Authorization: `Bearer ${TOKEN}` } })).json();
  if (sj.profile !== 'ct-organ' || !sj.params || !Array.isArray(sj.params.seed_mm)) fail(`the seeded job: ${JSON.stringify(sj)}`);
  writeFileSync(`${OUT}/seed.json`, JSON.stringify({ ijk: [target.i, target.j, target.k], seed_mm: sj.params.seed_mm, job: seedJob }));
  await page.uncheck('#seed-mode');
  ok(`seed click at voxel ${target.i},${target.j},${target.k}: "${seedMsg}"; the API has job ${seedJob} with seed_mm ${sj.params.seed_mm}`);

  // the mesh
  const tMesh = Date.now();
  await page.click('#open-mesh');
  await page.waitForFunction(() => window.tpViewer.mesh, null, { timeout: 60000 });
  ok(`mesh downloaded, parsed and drawn in ${((Date.now() - tMesh) / 1000).toFixed(1)} s`);
  const m1 = await shot(page.locator('#mesh3d canvas'), 'mesh');
  if (m1.distinct < 20) fail(`mesh canvas looks blank: ${JSON.stringify(m1)}`);
  await page.evaluate(() => { const c = document.querySelector('#clip'); c.value = 50; c.dispatchEvent(new Event('input')); });
  const clipInfo = await page.textContent('#clip-info');
  const cut = await page.evaluate(() => window.tpViewer.mesh.insideCount);
  if (!(cut > 0)) fail(`the clip plane at 50 % cuts no tetrahedra: ${clipInfo}`);
  await page.selectOption('#colour', 'dihedral');
  const m2 = await shot(page.locator('#mesh3d canvas'), 'mesh-clipped-dihedral');
  if (m2.distinct < 20) fail(`clipped mesh canvas looks blank: ${JSON.stringify(m2)}`);
  if (!(await page.locator('#meshbox svg.plot rect.bar').count())) fail('no quality histogram');
  ok(`mesh: ${await page.textContent('#meshbox p')}; ${clipInfo}; histogram shown`);

  // the landmark: mesh points through the slice view's transform land on the mask, and through
  // the mesh view's camera on a drawn (non-background) pixel of the mesh canvas
  await page.evaluate(() => { const c = document.querySelector('#clip'); c.value = 100; c.dispatchEvent(new Event('input')); });
  const lm = await page.evaluate(() => {
    const { slice: s, mesh: mv } = window.tpViewer, P = mv.mesh.points;
    const faces = mv.faces, n = Math.min(200, faces.length);
    let onMask = 0, onMesh = 0, tried = 0;
    const gl = mv.renderer.getContext(), px = new Uint8Array(4);
    mv.render();
    for (let f = 0; f < n; f++) {
      const v = faces[Math.floor((f * faces.length) / n)][0];
      const p = [P[3 * v], P[3 * v + 1], P[3 * v + 2]];
      tried++;
      const c = s.lpsToCanvas(p), [i, j, k] = c.ijk.map(Math.round);
      let hit = 0;
      for (let a = -1; a <= 1; a++) for (let b = -1; b <= 1; b++) for (let e = -1; e <= 1; e++) hit |= s.label(i + a, j + b, k + e) ? 1 : 0;
      onMask += hit;
      const sc = mv.lpsToScreen(p);
      const x = Math.round(sc.x), y = mv.renderer.domElement.height - 1 - Math.round(sc.y);
      gl.readPixels(x, y, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
      if (!(px[0] === 0x20 && px[1] === 0x28 && px[2] === 0x30)) onMesh++;
    }
    // one landmark shown in both views: the first boundary point
    const v0 = faces[0][0], p0 = [P[3 * v0], P[3 * v0 + 1], P[3 * v0 + 2]];
    return { tried, onMask, onMesh, p0, slice: s.lpsToCanvas(p0), screen: mv.lpsToScreen(p0) };
  });
  if (lm.onMask < lm.tried * 0.95) fail(`landmarks: only ${lm.onMask}/${lm.tried} mesh boundary points fall on the mask in the slice frame`);
  if (lm.onMesh < lm.tried * 0.95) fail(`landmarks: only ${lm.onMesh}/${lm.tried} mesh boundary points project onto the drawn mesh`);
  ok(`landmark: LPS ${lm.p0.map((c) => c.toFixed(1))} at slice ${lm.slice.k} pixel (${lm.slice.x.toFixed(1)}, ${lm.slice.y.toFixed(1)}), mesh canvas (${lm.screen.x.toFixed(1)}, ${lm.screen.y.toFixed(1)}); ${lm.onMask}/${lm.tried} boundary points on the mask (within a voxel), ${lm.onMesh}/${lm.tried} on drawn mesh pixels`);

  // request a job from the viewer: ct-bone
  await page.selectOption('#request-profile', 'ct-bone');
  await page.click('#request');
  // the bar still holds the seeded job's message: wait for the answer naming this profile
  await page.waitForFunction(() => /^job \d+ (queued|running) \(ct-bone\)/.test(document.querySelector('#msg')?.textContent || ''));
  const msg = await page.textContent('#msg');
  const jobId = +msg.match(/job (\d+)/)[1];
  const r = await fetch(`${URL}/api/v1/jobs/${jobId}`, { headers: { Authorization: `Bearer ${TOKEN}` } });
  const job = await r.json();
  if (job.profile !== 'ct-bone' || !['queued', 'running'].includes(job.state) || job.series_uid !== SERIES)
    fail(`the API does not show the requested job: ${JSON.stringify(job)}`);
  ok(`requested from the viewer: "${msg}"; the API has job ${jobId} ${job.state}`);
  writeFileSync(`${OUT}/job.json`, JSON.stringify(job));

  // jobs page (cancel the ct-bone job as admin) and schedule page
  await page.goto(`${URL}/#/jobs`);
  await page.waitForSelector(`#jobs tr[data-id="${jobId}"] button.cancel`);
  await shot(page.locator('#jobs'), 'jobs');
  await page.click(`#jobs tr[data-id="${jobId}"] button.cancel`);
  for (let i = 0; i < 100; i++) {
    const j = await (await fetch(`${URL}/api/v1/jobs/${jobId}`, { headers: { Authorization: `Bearer ${TOKEN}` } })).json();
    if (j.cancel_requested || j.state === 'cancelled') { ok(`cancel from the jobs page: job ${jobId} ${j.state}, cancel_requested ${j.cancel_requested}`); break; }
    if (i === 99) fail(`cancel did not reach the job: ${JSON.stringify(j)}`);
    await new Promise((res) => setTimeout(res, 100));
  }
  await page.goto(`${URL}/#/schedule`);
  await page.waitForSelector('svg.plot polyline.mean');
  const s = await shot(page.locator('svg.plot').first(), 'schedule');
  if (s.distinct < 3) fail('schedule plot blank');
  const planned = await page.evaluate(() => document.querySelectorAll('#reservation-plot rect.planned').length);
  const sched = await (await fetch(`${URL}/api/v1/schedule`, { headers: { Authorization: `Bearer ${TOKEN}` } })).json();
  const future = sched.reservation.by_bin.filter((v) => v !== null).length;
  if (!future || planned < future - 1 || planned > future + 1)
    fail(`reservation plot: ${planned} planned bins drawn, the API plans ${future}`);
  ok(`schedule: ${await page.textContent('#reservation')}; reservation over the day: ${planned} bins drawn`);
} finally {
  await browser.close();
}
if (errors.length) fail(`browser errors:\n  ${errors.join('\n  ')}`);
ok('no console error');
