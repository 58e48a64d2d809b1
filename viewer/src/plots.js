// Plots as SVG: the mesh's dihedral histogram and the day's call peaks.
const NS = 'http://www.w3.org/2000/svg';

function el(name, attrs, text) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

function frame(w, h) { return el('svg', { width: w, height: h, viewBox: `0 0 ${w} ${h}`, class: 'plot' }); }

// counts per bin of bin_degrees: bars, the x axis in degrees
export function histogram(counts, binDegrees, title) {
  const W = 360, H = 200, L = 40, B = 24, svg = frame(W, H);
  const max = Math.max(1, ...counts), bw = (W - L - 8) / counts.length;
  svg.appendChild(el('text', { x: L, y: 12, class: 'title' }, title));
  counts.forEach((c, i) => {
    const h = ((H - B - 20) * c) / max;
    svg.appendChild(el('rect', { x: L + i * bw, y: H - B - h, width: Math.max(1, bw - 1), height: h, class: 'bar' }));
  });
  for (let d = 0; d <= 180; d += 30)
    svg.appendChild(el('text', { x: L + (d / binDegrees) * bw, y: H - 8, class: 'tick' }, `${d}°`));
  svg.appendChild(el('text', { x: 2, y: 30, class: 'tick' }, String(max)));
  return svg;
}

// the schedule: mean and upper call rate per bin, today's calls, peak bins shaded, now marked
export function schedulePlot(s) {
  const W = 760, H = 260, L = 40, B = 24, svg = frame(W, H);
  const n = s.mean.length, max = Math.max(1, ...s.upper, ...s.today, ...s.mean);
  const x = (i) => L + ((W - L - 8) * i) / n, y = (v) => H - B - ((H - B - 16) * v) / max;
  s.peak.forEach((p, i) => { if (p) svg.appendChild(el('rect', { x: x(i), y: 8, width: x(1) - x(0), height: H - B - 8, class: 'peak' })); });
  const line = (v, cls) => svg.appendChild(el('polyline', {
    points: v.map((c, i) => `${x(i + 0.5).toFixed(1)},${y(c).toFixed(1)}`).join(' '), class: cls,
  }));
  line(s.upper, 'upper');
  line(s.mean, 'mean');
  s.today.forEach((c, i) => { if (c) svg.appendChild(el('rect', { x: x(i) + 1, y: y(c), width: x(1) - x(0) - 2, height: H - B - y(c), class: 'today' })); });
  svg.appendChild(el('line', { x1: x(s.bin_now), x2: x(s.bin_now), y1: 8, y2: H - B, class: 'now' }));
  for (let hr = 0; hr <= 24; hr += 3) svg.appendChild(el('text', { x: x((hr * 60) / s.bin_minutes) - 6, y: H - 8, class: 'tick' }, `${hr}h`));
  svg.appendChild(el('text', { x: 2, y: 20, class: 'tick' }, max.toFixed(1)));
  return svg;
}

// the reservation planned for each remaining bin of today (worker slots kept for on-demand jobs),
// on the schedule plot's time axis; past bins (null) left empty
export function reservationPlot(s) {
  const W = 760, H = 70, L = 40, B = 18, svg = frame(W, H);
  svg.setAttribute('id', 'reservation-plot');
  const r = s.reservation, n = r.by_bin.length, slots = Math.max(1, r.slots);
  const x = (i) => L + ((W - L - 8) * i) / n, y = (v) => H - B - ((H - B - 6) * v) / slots;
  r.by_bin.forEach((v, i) => {
    if (v === null) return;
    svg.appendChild(el('rect', { x: x(i), y: y(v), width: x(1) - x(0), height: H - B - y(v), class: 'reserve' }));
    svg.appendChild(el('rect', { x: x(i), y: H - B - 1, width: x(1) - x(0), height: 1, class: 'planned' }));
  });
  svg.appendChild(el('line', { x1: x(s.bin_now), x2: x(s.bin_now), y1: 4, y2: H - B, class: 'now' }));
  for (let hr = 0; hr <= 24; hr += 3) svg.appendChild(el('text', { x: x((hr * 60) / s.bin_minutes) - 6, y: H - 4, class: 'tick' }, `${hr}h`));
  svg.appendChild(el('text', { x: 2, y: 14, class: 'tick' }, `${slots} slots`));
  return svg;
}
