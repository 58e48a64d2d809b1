// The patient frame shared by the slice view and the mesh view. The worker's NIfTI files keep
// the volume's geometry as a RAS sform (NIfTI's convention); the mesh's points are DICOM LPS
// millimetres. Both views go through these two functions, so a point lands on the same place.
export function ijkToLpsMatrix(affineRas) {
  // LPS = diag(-1, -1, 1) * RAS
  const m = affineRas.map((row) => row.slice());
  for (let c = 0; c < 4; c++) { m[0][c] = -m[0][c]; m[1][c] = -m[1][c]; }
  return m;
}

export function apply(m, p) {
  return [0, 1, 2].map((r) => m[r][0] * p[0] + m[r][1] * p[1] + m[r][2] * p[2] + m[r][3]);
}

export function invert(m) {
  // 4x4 affine with last row 0 0 0 1: invert the 3x3 and the translation
  const a = m[0][0], b = m[0][1], c = m[0][2], d = m[1][0], e = m[1][1], f = m[1][2];
  const g = m[2][0], h = m[2][1], i = m[2][2];
  const A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
  const det = a * A + b * B + c * C;
  const inv = [
    [A / det, -(b * i - c * h) / det, (b * f - c * e) / det],
    [B / det, (a * i - c * g) / det, -(a * f - c * d) / det],
    [C / det, -(a * h - b * g) / det, (a * e - b * d) / det],
  ];
  const t = [m[0][3], m[1][3], m[2][3]];
  const out = inv.map((row) => [...row, -(row[0] * t[0] + row[1] * t[1] + row[2] * t[2])]);
  out.push([0, 0, 0, 1]);
  return out;
}
