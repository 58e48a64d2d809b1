// The worker's VTU (worker/io/vtu.h): VTK XML UnstructuredGrid, little endian, every array in one
// raw <AppendedData> section, header_type UInt64 (or UInt32), each array either uncompressed
// ([byte count] then the bytes) or vtkZLibDataCompressor blocks ([nblocks, block size, last
// block size, compressed size of each block], then the zlib streams).
import { unzlibSync } from 'fflate';

const TYPES = {
  Float64: Float64Array, Float32: Float32Array, Int64: BigInt64Array, Int32: Int32Array,
  UInt8: Uint8Array, UInt32: Uint32Array, UInt64: BigUint64Array,
};

function attr(tag, name) {
  const m = tag.match(new RegExp(`\\s${name}="([^"]*)"`));
  return m ? m[1] : null;
}

export function parseVtu(buf) {
  const bytes = new Uint8Array(buf);
  const marker = new TextEncoder().encode('<AppendedData');
  let at = -1;
  outer: for (let i = 0; i + marker.length < bytes.length; i++) {
    for (let k = 0; k < marker.length; k++) if (bytes[i + k] !== marker[k]) continue outer;
    at = i;
    break;
  }
  if (at < 0) throw new Error('VTU: no AppendedData');
  const head = new TextDecoder().decode(bytes.subarray(0, at + 64));
  const root = head.match(/<VTKFile[^>]*>/)[0];
  if (attr(root, 'byte_order') !== 'LittleEndian') throw new Error('VTU: not little endian');
  const h64 = attr(root, 'header_type') !== 'UInt32';
  const zlib = attr(root, 'compressor') === 'vtkZLibDataCompressor';
  const enc = attr(head.slice(at), 'encoding');
  if (enc !== 'raw') throw new Error(`VTU: appended encoding ${enc} is not raw`);
  let base = at;
  while (bytes[base] !== 0x5f) base++; // '_'
  base++;
  const piece = head.match(/<Piece[^>]*>/)[0];
  const nv = +attr(piece, 'NumberOfPoints'), nt = +attr(piece, 'NumberOfCells');
  const dv = new DataView(buf);
  const word = (p) => (h64 ? Number(dv.getBigUint64(p, true)) : dv.getUint32(p, true));
  const ws = h64 ? 8 : 4;
  const arrays = {};
  for (const tag of head.match(/<DataArray[^>]*>/g) || []) {
    const name = attr(tag, 'Name'), T = TYPES[attr(tag, 'type')];
    let p = base + +attr(tag, 'offset');
    let raw;
    if (zlib) {
      const nb = word(p), last = word(p + 2 * ws), bs = word(p + ws);
      const sizes = [];
      for (let b = 0; b < nb; b++) sizes.push(word(p + (3 + b) * ws));
      p += (3 + nb) * ws;
      const total = nb ? (nb - 1) * bs + (last || bs) : 0;
      raw = new Uint8Array(total);
      let o = 0;
      for (const s of sizes) {
        const part = unzlibSync(bytes.subarray(p, p + s));
        raw.set(part, o);
        o += part.length;
        p += s;
      }
    } else {
      const n = word(p);
      raw = bytes.slice(p + ws, p + ws + n);
    }
    arrays[name] = new T(raw.buffer, raw.byteOffset, raw.byteLength / T.BYTES_PER_ELEMENT);
  }
  const conn = arrays.connectivity;
  const tets = new Uint32Array(4 * nt);
  for (let i = 0; i < 4 * nt; i++) tets[i] = Number(conn[i]);
  return {
    nv, nt, points: arrays.Points, tets,
    region: arrays.region || new Int32Array(nt).fill(1),
    minDihedral: arrays.min_dihedral || new Float64Array(nt),
  };
}

// The boundary surface: the tetrahedron faces that belong to one tetrahedron only, oriented
// outwards (the opposite vertex behind), each with its tetrahedron's index.
export function boundaryFaces(mesh) {
  const faces = new Map();
  const T = mesh.tets, P = mesh.points;
  const key = (a, b, c) => { const s = [a, b, c].sort((x, y) => x - y); return `${s[0]},${s[1]},${s[2]}`; };
  const F = [[1, 2, 3, 0], [0, 3, 2, 1], [0, 1, 3, 2], [0, 2, 1, 3]];
  for (let t = 0; t < mesh.nt; t++) {
    for (const [a, b, c, d] of F) {
      const v = [T[4 * t + a], T[4 * t + b], T[4 * t + c], T[4 * t + d]];
      const k = key(v[0], v[1], v[2]);
      if (faces.has(k)) faces.delete(k);
      else faces.set(k, [v[0], v[1], v[2], v[3], t]);
    }
  }
  const out = [];
  for (const [a, b, c, d, t] of faces.values()) {
    // orient so that the fourth vertex is behind the face
    const e1 = [0, 1, 2].map((i) => P[3 * b + i] - P[3 * a + i]);
    const e2 = [0, 1, 2].map((i) => P[3 * c + i] - P[3 * a + i]);
    const n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    const w = [0, 1, 2].map((i) => P[3 * d + i] - P[3 * a + i]);
    if (n[0] * w[0] + n[1] * w[1] + n[2] * w[2] > 0) out.push([a, c, b, t]);
    else out.push([a, b, c, t]);
  }
  return out;
}
