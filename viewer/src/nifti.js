// NIfTI-1 (.nii.gz) through nifti-reader-js: header, voxels as a typed array, the ijk -> LPS matrix.
import * as nifti from 'nifti-reader-js';
import { ijkToLpsMatrix, invert } from './frame.js';

export function readNifti(buf) {
  let data = buf;
  if (nifti.isCompressed(data)) data = nifti.decompress(data);
  if (!nifti.isNIFTI(data)) throw new Error('not a NIfTI-1 file');
  const hdr = nifti.readHeader(data);
  const img = nifti.readImage(hdr, data);
  const T = {
    [nifti.NIFTI1.TYPE_UINT8]: Uint8Array, [nifti.NIFTI1.TYPE_INT16]: Int16Array,
    [nifti.NIFTI1.TYPE_INT32]: Int32Array, [nifti.NIFTI1.TYPE_FLOAT32]: Float32Array,
    [nifti.NIFTI1.TYPE_FLOAT64]: Float64Array, [nifti.NIFTI1.TYPE_UINT16]: Uint16Array,
  }[hdr.datatypeCode];
  if (!T) throw new Error(`NIfTI datatype ${hdr.datatypeCode} not shown`);
  const dim = [hdr.dims[1], hdr.dims[2], Math.max(1, hdr.dims[3])];
  const slope = hdr.scl_slope && isFinite(hdr.scl_slope) ? hdr.scl_slope : 1;
  const inter = isFinite(hdr.scl_inter) ? hdr.scl_inter : 0;
  const toLps = ijkToLpsMatrix(hdr.affine);
  return { dim, voxels: new T(img), slope, inter, toLps, toIjk: invert(toLps) };
}
