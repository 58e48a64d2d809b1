// tetrapacs viewer: hash routes over the REST API only (api.js). #/studies, #/study/UID,
// #/series/UID, #/jobs, #/schedule; sign-in first. window.tpViewer exposes the live views and
// their frame functions (the browser test's landmark check uses the same transforms as the views).
import './style.css';
import { api, apiFile, ApiError, token } from './api.js';
import { readNifti } from './nifti.js';
import { SliceView, PRESETS } from './slices.js';
import { parseVtu } from './vtu.js';
import { MeshView } from './mesh3d.js';
import { histogram, reservationPlot, schedulePlot } from './plots.js';

const app = document.getElementById('app');
const state = window.tpViewer = { slice: null, mesh: null, series: null, profile: null, timer: null };

function h(tag, attrs, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else if (v !== false && v !== null && v !== undefined) e.setAttribute(k, v === true ? '' : v);
  }
  for (const k of kids.flat()) if (k !== null && k !== undefined) e.append(k instanceof Node ? k : String(k));
  return e;
}

function say(msg, cls = 'info') {
  let bar = document.getElementById('msg');
  if (!bar) { bar = h('div', { id: 'msg' }); app.prepend(bar); }
  bar.className = cls;
  bar.textContent = msg;
}

function fail(e) {
  if (e instanceof ApiError && e.status === 401) { token.clear(); location.hash = '#/signin'; return; }
  say(e.message || String(e), 'error');
}

// ---- sign-in ----
function signin() {
  const input = h('input', { id: 'token', type: 'password', size: 50, placeholder: 'paste the token (tetrapacsd token create)' });
  const go = async (ev) => {
    ev.preventDefault();
    token.set(input.value.trim());
    try { await api('/studies?limit=1'); location.hash = '#/studies'; } catch (e) { token.clear(); say(`sign-in refused: ${e.message}`, 'error'); }
  };
  app.replaceChildren(h('form', { id: 'signin', onsubmit: go }, h('h2', {}, 'Sign in'), input, ' ', h('button', { type: 'submit' }, 'Sign in')));
  input.focus();
}

// ---- studies ----
async function studies(q) {
  const fields = [['PatientName', 'patient'], ['StudyDate', 'date (YYYYMMDD or a range)'], ['Modality', 'modality'], ['AccessionNumber', 'accession']];
  const inputs = fields.map(([k, p]) => h('input', { name: k, placeholder: p, value: q.get(k) || '' }));
  const form = h('form', { id: 'search', onsubmit: (ev) => {
    ev.preventDefault();
    const s = new URLSearchParams();
    inputs.forEach((i) => i.value.trim() && s.set(i.name, i.value.trim()));
    location.hash = `#/studies?${s}`;
  } }, inputs, h('button', { type: 'submit' }, 'Search'));
  const table = h('table', { id: 'studies' });
  app.replaceChildren(h('h2', {}, 'Studies'), form, table);
  const s = new URLSearchParams();
  for (const [k] of fields) if (q.get(k)) s.set(k, q.get(k));
  s.set('limit', '100');
  const { body } = await api(`/studies?${s}`);
  table.append(h('tr', {}, ['Patient', 'ID', 'Date', 'Modalities', 'Accession', 'Description', 'Series'].map((t) => h('th', {}, t))));
  for (const st of body.studies)
    table.append(h('tr', { class: 'study' },
      h('td', {}, h('a', { href: `#/study/${st.StudyInstanceUID}` }, st.PatientName || '(no name)')),
      h('td', {}, st.PatientID), h('td', {}, st.StudyDate), h('td', {}, (st.ModalitiesInStudy || []).join(' ')),
      h('td', {}, st.AccessionNumber), h('td', {}, st.StudyDescription), h('td', {}, st.NumberOfStudyRelatedSeries)));
  table.after(h('p', {}, `${body.total} studies${body.more ? ' (first 100 shown)' : ''}`));
}

function resultCells(results) {
  return h('span', { class: 'results' }, Object.entries(results || {}).filter(([, r]) => r.state !== 'none')
    .map(([p, r]) => h('span', { class: `rs rs-${r.state}` }, `${p}: ${r.state}`)));
}

async function study(uid) {
  const table = h('table', { id: 'series' });
  app.replaceChildren(h('h2', {}, 'Series of the study'), h('p', {}, uid), table);
  const { body } = await api(`/studies/${uid}/series`);
  table.append(h('tr', {}, ['#', 'Modality', 'Description', 'Instances', 'State', 'Results per profile'].map((t) => h('th', {}, t))));
  for (const se of body.series) {
    const res = h('td', {}, '…');
    table.append(h('tr', { class: 'series' }, h('td', {}, se.SeriesNumber), h('td', {}, se.Modality),
      h('td', {}, h('a', { href: `#/series/${se.SeriesInstanceUID}` }, se.SeriesDescription || se.SeriesInstanceUID)),
      h('td', {}, se.NumberOfSeriesRelatedInstances), h('td', {}, se.state), res));
    api(`/series/${se.SeriesInstanceUID}`).then(({ body: d }) => res.replaceChildren(resultCells(d.results))).catch(fail);
  }
}

// ---- one series: slices, mask, mesh ----
async function series(uid, q) {
  const { body: se } = await api(`/series/${uid}`);
  state.series = se;
  const ready = Object.entries(se.results || {}).filter(([, r]) => r.state === 'ready' || r.state === 'stale').map(([p]) => p);
  const profile = q.get('profile') || ready[0] || null;
  state.profile = profile;
  const profiles = Object.keys(se.results || {});
  const pick = h('select', { id: 'profile', onchange: () => { location.hash = `#/series/${uid}?profile=${pick.value}`; } },
    profiles.map((p) => h('option', { value: p, selected: p === profile }, `${p} (${se.results[p].state})`)));
  const reqProfile = h('select', { id: 'request-profile' }, profiles.filter((p) => p !== 'ct-organ').map((p) => h('option', { value: p }, p)));
  const requestBtn = h('button', { id: 'request', onclick: async () => {
    try {
      const { body } = await api(`/series/${uid}/jobs`, { method: 'POST', body: { profile: reqProfile.value } });
      say(`job ${body.id} ${body.state} (${body.profile})${body.joined ? ', joined an active job' : ''}`);
    } catch (e) { fail(e); }
  } }, 'Request');
  const seedMode = h('input', { type: 'checkbox', id: 'seed-mode' });
  app.replaceChildren(
    h('h2', {}, `${se.Modality} series ${se.SeriesNumber ?? ''} ${se.SeriesDescription || ''}`),
    h('p', {}, `${uid} · ${se.NumberOfSeriesRelatedInstances} instances · ${se.state} · `, resultCells(se.results)),
    h('div', { class: 'bar' }, 'Result: ', pick, ' · request a profile: ', reqProfile, requestBtn,
      ' · ', h('label', {}, seedMode, ' click a slice to seed a ct-organ job')),
    h('div', { id: 'views' }, h('div', { id: 'slicebox' }, '…'), h('div', { id: 'meshbox' })));
  if (!profile || !ready.includes(profile)) {
    document.getElementById('slicebox').textContent = 'No result of this profile yet: request one above (the volume comes with the result).';
    return;
  }
  const sv = await loadSlices(uid, profile, seedMode);
  document.getElementById('meshbox').append(h('button', { id: 'open-mesh', onclick: () => loadMesh(uid, profile, sv).catch(fail) }, 'Open the mesh'));
}

async function fileOf(uid, kind, profile) {
  const r = await apiFile(`/series/${uid}/${kind}?profile=${encodeURIComponent(profile)}`);
  if (r.status !== 200) throw new Error(`${kind} of ${profile}: not ready (${r.body && r.body.state})`);
  return r.data;
}

async function loadSlices(uid, profile, seedMode) {
  const box = document.getElementById('slicebox');
  box.textContent = 'loading the volume and the mask…';
  const [vb, mb] = await Promise.all([fileOf(uid, 'volume', profile), fileOf(uid, 'mask', profile)]);
  const vol = readNifti(vb), mask = readNifti(mb);
  if (vol.dim.join() !== mask.dim.join()) throw new Error(`the mask's grid ${mask.dim} is not the volume's ${vol.dim}`);
  const canvas = h('canvas', { id: 'slice' });
  const sv = state.slice = new SliceView(canvas, vol, mask);
  const pos = h('span', { id: 'slice-pos' });
  const wl = h('span', { id: 'wl' });
  const slider = h('input', { id: 'slice-k', type: 'range', min: 0, max: vol.dim[2] - 1, value: sv.k });
  const opacity = h('input', { id: 'opacity', type: 'range', min: 0, max: 100, value: 50 });
  const draw = () => {
    sv.render();
    const p = sv.slicePosition();
    pos.textContent = `slice ${sv.k + 1}/${vol.dim[2]} · z ${p[2].toFixed(1)} mm (LPS ${p.map((c) => c.toFixed(1)).join(', ')})`;
    wl.textContent = `W ${Math.round(sv.width)} L ${Math.round(sv.level)}`;
    slider.value = sv.k;
  };
  slider.addEventListener('input', () => { sv.k = +slider.value; draw(); });
  opacity.addEventListener('input', () => { sv.opacity = opacity.value / 100; draw(); });
  canvas.addEventListener('wheel', (ev) => { ev.preventDefault(); sv.k = Math.max(0, Math.min(vol.dim[2] - 1, sv.k + Math.sign(ev.deltaY))); draw(); });
  // drag: horizontal = window, vertical = level; a click (no drag) with seed mode on = a seed
  let drag = null;
  canvas.addEventListener('mousedown', (ev) => { drag = { x: ev.clientX, y: ev.clientY, w: sv.width, l: sv.level, moved: false }; });
  window.addEventListener('mousemove', (ev) => {
    if (!drag) return;
    const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 3) drag.moved = true;
    if (!drag.moved) return;
    sv.width = Math.max(1, drag.w + dx * 4);
    sv.level = drag.l - dy * 2;
    draw();
  });
  window.addEventListener('mouseup', () => { drag = null; });
  canvas.addEventListener('click', async (ev) => {
    if (!seedMode.checked || (drag && drag.moved)) return;
    const { lps, ijk } = sv.eventToLps(ev);
    const seed = lps.map((c) => Math.round(c * 100) / 100);
    try {
      const { body } = await api(`/series/${uid}/jobs`, { method: 'POST', body: { profile: 'ct-organ', params: { seed_mm: seed } } });
      say(`ct-organ job ${body.id} ${body.state}: seed at voxel ${ijk.join(',')} = LPS ${seed.join(', ')} mm`);
    } catch (e) { fail(e); }
  });
  const presets = Object.entries(PRESETS).map(([name, [w, l]]) =>
    h('button', { class: 'preset', 'data-preset': name, onclick: () => { sv.width = w; sv.level = l; draw(); } }, name));
  box.replaceChildren(canvas, h('div', {}, slider, pos), h('div', {}, 'window/level: ', presets, ' ', wl, ' (drag on the image)'),
    h('div', {}, 'mask opacity ', opacity));
  draw();
  state.drawSlice = draw;
  return sv;
}

async function loadMesh(uid, profile, sv) {
  const box = document.getElementById('meshbox');
  box.textContent = 'loading the mesh…';
  const [buf, rep] = await Promise.all([fileOf(uid, 'mesh', profile), api(`/series/${uid}/report?profile=${encodeURIComponent(profile)}`)]);
  const mesh = parseVtu(buf);
  box.replaceChildren();
  const view = h('div', { id: 'mesh3d' });
  box.append(view);
  const mv = state.mesh = new MeshView(view, mesh);
  const mode = h('select', { id: 'colour', onchange: () => mv.setMode(mode.value) },
    h('option', { value: 'region' }, 'colour by region'), h('option', { value: 'dihedral' }, 'colour by minimum dihedral'));
  const axis = h('select', { id: 'clip-axis' }, ['x (L)', 'y (P)', 'z (S)'].map((t, i) => h('option', { value: i, selected: i === 2 }, t)));
  const clip = h('input', { id: 'clip', type: 'range', min: 0, max: 100, value: 100 });
  const clipInfo = h('span', { id: 'clip-info' });
  const onClip = () => {
    const f = +clip.value;
    mv.setClip(+axis.value, f >= 100 ? null : f / 100);
    clipInfo.textContent = f >= 100 ? 'no clip' : `clip at ${mv.clipAt.toFixed(1)} mm: ${mv.insideCount} tetrahedra cut`;
  };
  clip.addEventListener('input', onClip);
  axis.addEventListener('change', onClip);
  box.append(h('div', {}, mode, ' clip plane ', axis, clip, clipInfo),
    h('p', {}, `${mesh.nv} points, ${mesh.nt} tetrahedra, ${mv.faces.length} boundary triangles (LPS mm; drag to rotate, wheel to zoom)`));
  const q = rep.body.mesh && rep.body.mesh.quality;
  if (q && q.dihedral_hist) box.append(histogram(q.dihedral_hist.counts, q.dihedral_hist.bin_degrees, `dihedral angles (min ${q.min_dihedral.toFixed(1)}°)`));
  onClip();
  return mv;
}

// ---- jobs ----
async function jobs() {
  const table = h('table', { id: 'jobs' });
  app.replaceChildren(h('h2', {}, 'Jobs'), h('p', {}, 'queued and running first; refreshed every 2 s. Cancel and retry need an admin token.'), table);
  const refresh = async () => {
    const { body } = await api('/jobs?limit=200');
    const order = { running: 0, queued: 1 };
    const list = body.jobs.slice().sort((a, b) => (order[a.state] ?? 2) - (order[b.state] ?? 2) || b.id - a.id);
    table.replaceChildren(h('tr', {}, ['id', 'series', 'profile', 'class', 'state', 'progress', 'reason', ''].map((t) => h('th', {}, t))));
    for (const j of list) {
      const act = [];
      if (j.state === 'queued' || j.state === 'running')
        act.push(h('button', { class: 'cancel', onclick: () => api(`/jobs/${j.id}`, { method: 'DELETE' }).then(refresh).catch(fail) }, 'cancel'));
      if (j.state === 'failed' || j.state === 'cancelled')
        act.push(h('button', { class: 'retry', onclick: () => api(`/series/${j.series_uid}/jobs`, { method: 'POST', body: { profile: j.profile, params: j.params } }).then(refresh).catch(fail) }, 'retry'));
      const f = j.progress ? j.progress.fraction || 0 : 0;
      table.append(h('tr', { class: `job job-${j.state}`, 'data-id': j.id }, h('td', {}, j.id),
        h('td', {}, h('a', { href: `#/series/${j.series_uid}` }, j.series_uid.slice(-16))), h('td', {}, j.profile), h('td', {}, j.class),
        h('td', {}, j.state), h('td', {}, h('progress', { max: 1, value: f }), ` ${(f * 100).toFixed(0)}% ${j.progress && j.progress.stage ? j.progress.stage : ''}`),
        h('td', {}, j.reason || ''), h('td', {}, act)));
    }
  };
  await refresh();
  state.timer = setInterval(() => refresh().catch(fail), 2000);
}

// ---- schedule ----
async function schedule() {
  const { body: s } = await api('/schedule');
  const r = s.reservation;
  app.replaceChildren(h('h2', {}, `Schedule ${s.date} (${s.day_type}, policy ${s.policy})`),
    h('p', {}, `calls per ${s.bin_minutes} min: model mean (line), upper (dashed), today (bars); peak bins shaded; now = ${s.clock.now}`),
    schedulePlot(s),
    h('p', {}, 'worker slots reserved for on-demand jobs over the rest of today (planned from the forecast):'),
    reservationPlot(s),
    h('p', { id: 'reservation' }, `reservation: ${r.reserved} of ${r.slots} worker slots kept for on-demand jobs (on-demand share ${(r.od_share * 100).toFixed(1)} %), next peak ${r.next_peak || 'none today'}`),
    h('p', {}, `queue: ${JSON.stringify(s.queue)}`));
}

// ---- routing ----
async function route() {
  clearInterval(state.timer);
  const [path, qs] = (location.hash.slice(1) || '/studies').split('?');
  const q = new URLSearchParams(qs || '');
  const signed = !!token.get();
  document.getElementById('signout').hidden = !signed;
  if (!signed && path !== '/signin') { location.hash = '#/signin'; return; }
  const parts = path.split('/').filter(Boolean);
  try {
    if (parts[0] === 'signin') signin();
    else if (parts[0] === 'study') await study(parts[1]);
    else if (parts[0] === 'series') await series(parts[1], q);
    else if (parts[0] === 'jobs') await jobs();
    else if (parts[0] === 'schedule') await schedule();
    else await studies(q);
  } catch (e) { fail(e); }
}

document.getElementById('signout').addEventListener('click', () => { token.clear(); location.hash = '#/signin'; });
window.addEventListener('hashchange', route);
route();
