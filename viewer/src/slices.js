// The slice view: one axial plane (k) of the volume on a canvas (i to the right, j down), the
// window/level applied, the mask's labels blended on top in their colours; the slice's position
// is the LPS millimetres of its centre. A click gives the voxel and its LPS point (the seed).
import { apply } from './frame.js';

export const PRESETS = {
  'soft tissue': [400, 40], bone: [1800, 400], lung: [1500, -600], brain: [80, 40],
};

// label colours (r, g, b): label n uses COLOURS[(n - 1) % length]
export const COLOURS = [
  [255, 64, 64], [64, 200, 255], [80, 255, 80], [255, 200, 40], [200, 80, 255], [255, 128, 0],
];

export class SliceView {
  constructor(canvas, vol, mask) {
    this.canvas = canvas;
    this.vol = vol;
    this.mask = mask;
    this.k = Math.floor(vol.dim[2] / 2);
    [this.width, this.level] = PRESETS['soft tissue'];
    this.opacity = 0.5;
    canvas.width = vol.dim[0];
    canvas.height = vol.dim[1];
    // square pixels on screen: the canvas is stretched by the voxel spacing
    const sx = Math.hypot(vol.toLps[0][0], vol.toLps[1][0], vol.toLps[2][0]);
    const sy = Math.hypot(vol.toLps[0][1], vol.toLps[1][1], vol.toLps[2][1]);
    const scale = 512 / Math.max(vol.dim[0] * sx, vol.dim[1] * sy);
    canvas.style.width = `${Math.round(vol.dim[0] * sx * scale)}px`;
    canvas.style.height = `${Math.round(vol.dim[1] * sy * scale)}px`;
    this.ctx = canvas.getContext('2d', { willReadFrequently: true });
    this.image = this.ctx.createImageData(vol.dim[0], vol.dim[1]);
  }

  // the mask voxel value at (i, j, k), 0 outside or without a mask
  label(i, j, k) {
    const m = this.mask, d = this.vol.dim;
    if (!m || i < 0 || j < 0 || k < 0 || i >= d[0] || j >= d[1] || k >= d[2]) return 0;
    return m.voxels[i + d[0] * (j + d[1] * k)];
  }

  render() {
    const [nx, ny] = this.vol.dim, off = nx * ny * this.k;
    const v = this.vol.voxels, s = this.vol.slope, b = this.vol.inter;
    const lo = this.level - this.width / 2, w = this.width, px = this.image.data;
    const m = this.mask ? this.mask.voxels : null, a = this.opacity;
    for (let n = 0; n < nx * ny; n++) {
      let g = ((v[off + n] * s + b - lo) / w) * 255;
      g = g < 0 ? 0 : g > 255 ? 255 : g;
      let r = g, gg = g, bb = g;
      const l = m ? m[off + n] : 0;
      if (l) {
        const c = COLOURS[(l - 1) % COLOURS.length];
        r = g * (1 - a) + c[0] * a; gg = g * (1 - a) + c[1] * a; bb = g * (1 - a) + c[2] * a;
      }
      px[4 * n] = r; px[4 * n + 1] = gg; px[4 * n + 2] = bb; px[4 * n + 3] = 255;
    }
    this.ctx.putImageData(this.image, 0, 0);
  }

  // the centre of the slice in LPS mm
  slicePosition() {
    return apply(this.vol.toLps, [(this.vol.dim[0] - 1) / 2, (this.vol.dim[1] - 1) / 2, this.k]);
  }

  // canvas pixel (backing store coordinates) of a patient point, and its slice
  lpsToCanvas(p) {
    const [i, j, k] = apply(this.vol.toIjk, p);
    return { x: i + 0.5, y: j + 0.5, k: Math.round(k), ijk: [i, j, k] };
  }

  // LPS of a mouse event on the canvas (the voxel's centre)
  eventToLps(ev) {
    const r = this.canvas.getBoundingClientRect();
    const i = Math.floor(((ev.clientX - r.left) / r.width) * this.vol.dim[0]);
    const j = Math.floor(((ev.clientY - r.top) / r.height) * this.vol.dim[1]);
    return { ijk: [i, j, this.k], lps: apply(this.vol.toLps, [i, j, this.k]) };
  }
}
