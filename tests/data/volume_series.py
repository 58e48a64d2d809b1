#!/usr/bin/python3
"""Series assembly of tetrapacs-worker volume on small synthetic series made here with DCMTK's
dump2dcm (and dcmcrle / dcmcjpls for compressed copies); nothing binary is committed.

Each image's pixel values encode where it must land (its true slice index, its stack), so a
wrong order, a wrong stack or a wrong value shows up as a mismatch, not as a plausible volume.
Covers: sorting by position along the normal (shuffled file names, reversed InstanceNumbers,
oblique orientation), gaps refused (TP_ESPACING) or resampled by option, stacks split by
EchoNumbers / ImageType / AcquisitionNumber / TemporalPositionIdentifier with the first loaded
and --all-stacks 4-D, gantry tilt detected with an exact sheared grid, MONOCHROME1, signed and
unsigned 8/16-bit, BitsStored 12 with junk above HighBit, Rescale Slope/Intercept, classic and
enhanced multi-frame, RLE / JPEG-LS copies, the classic-image reading (header parsed up to group
0029, Pixel Data found at the end of the file; vendor groups, implicit VR, odd 8-bit sizes) and each
case that falls back to the whole parse (trailing padding, Pixel Data longer than the image,
NumberOfFrames, a truncated file), and the refusals (mixed series, missing geometry,
non-DICOM, truncated files) with their exit codes from proto/errors.def."""
import json
import os
import random
import shutil
import struct
import subprocess
import sys
import tempfile

import nibabel as nb
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tplib import EXIT, WORKER, check, failures  # noqa: E402
TMP = tempfile.mkdtemp(prefix="tp-volume-series.")
random.seed(7)



def ds(v):
    return "\\".join(repr(float(x)) for x in v)


def mkdcm(path, px, ipp=(0, 0, 0), iop=(1, 0, 0, 0, 1, 0), spacing=(0.5, 0.8), series="1.2.826.0.1.3680043.10.1001.9.1",
          bits=16, stored=None, signed=0, photometric="MONOCHROME2", extra=None, frames=1, raw_words=None, omit=(),
          xfer="+te"):
    """px: (frames, rows, cols) or (rows, cols) integer array of stored values."""
    px = np.asarray(px)
    if px.ndim == 2:
        px = px[None]
    stored = stored or bits
    rows, cols = px.shape[1:]
    el = {
        "(0008,0016)": ("UI", "=MRImageStorage"),
        "(0008,0018)": ("UI", f"[1.2.826.0.1.3680043.10.1001.9.{random.randrange(10**9)}]"),
        "(0008,0060)": ("CS", "[MR]"),
        "(0020,000d)": ("UI", "[1.2.826.0.1.3680043.10.1001.9]"),
        "(0020,000e)": ("UI", f"[{series}]"),
        "(0020,0032)": ("DS", f"[{ds(ipp)}]"),
        "(0020,0037)": ("DS", f"[{ds(iop)}]"),
        "(0028,0002)": ("US", "1"),
        "(0028,0004)": ("CS", f"[{photometric}]"),
        "(0028,0010)": ("US", str(rows)),
        "(0028,0011)": ("US", str(cols)),
        "(0028,0030)": ("DS", f"[{ds(spacing)}]"),
        "(0028,0100)": ("US", str(bits)),
        "(0028,0101)": ("US", str(stored)),
        "(0028,0102)": ("US", str(stored - 1)),
        "(0028,0103)": ("US", str(signed)),
    }
    if frames > 1:
        el["(0028,0008)"] = ("IS", f"[{frames}]")
    for k, v in (extra or {}).items():
        el[k] = v
    for k in omit:
        el.pop(k, None)
    raw = path + ".raw"
    if raw_words is not None:
        data = raw_words
    else:
        mask = (1 << stored) - 1
        vals = px.astype(np.int64) & mask
        data = vals.astype({8: np.uint8, 16: np.uint16, 32: np.uint32}[bits]).astype("<" + {8: "u1", 16: "u2", 32: "u4"}[bits]).tobytes()
    with open(raw, "wb") as f:
        f.write(data)
    lines = [f"{k} {vr} {v}" for k, (vr, v) in sorted(el.items()) if not k.startswith("(5200")]
    for k, (vr, v) in sorted(el.items()):
        if k.startswith("(5200"):
            lines.append(v)  # a pre-built sequence block
    lines.append(f"(7fe0,0010) {'OB' if bits == 8 else 'OW'} ={raw}")
    with open(path + ".dump", "w") as f:
        f.write("\n".join(lines) + "\n")
    subprocess.run(["dump2dcm", "-q", xfer, path + ".dump", path], check=True)
    os.remove(path + ".dump")
    os.remove(raw)


def run(*args):
    r = subprocess.run([WORKER, "volume", *args], capture_output=True, text=True)
    return r.returncode, r.stderr


def load(p):
    img = nb.load(p)
    return np.asarray(img.dataobj).astype(np.float64), img.affine


def lps(aff):
    return np.diag([-1, -1, 1, 1]) @ aff


def newdir(name):
    d = os.path.join(TMP, name)
    os.makedirs(d)
    return d


def pattern(k, t=0, rows=6, cols=5):
    """Unique per (row, col, slice, stack): value = 1000 t + 100 k + 10 j + i."""
    j, i = np.mgrid[0:rows, 0:cols]
    return 1000 * t + 100 * k + 10 * j + i


try:
    # 1. Sort by position along the normal: oblique plane, shuffled names, reversed InstanceNumbers
    d = newdir("sort")
    iop = (np.cos(0.3), np.sin(0.3), 0, 0, 0, -1)  # oblique coronal-ish
    rowv, colv = np.array(iop[:3]), np.array(iop[3:])
    nrm = np.cross(rowv, colv)
    order = list(range(8))
    random.shuffle(order)
    for n, k in enumerate(order):
        pos = np.array([10, -20, 30]) + 2.5 * k * nrm
        mkdcm(os.path.join(d, f"z{random.randrange(10**6):06d}_{n}"), pattern(k), ipp=pos, iop=iop,
              extra={"(0020,0013)": ("IS", f"[{100 - k}]")})
    out = os.path.join(TMP, "sort.nii")
    rc, err = run(d, "-o", out, "--report", out + ".json")
    if check(rc == 0, f"sort: converts ({err.strip()})"):
        v, aff = load(out)
        check(v.shape == (5, 6, 8) and all(np.array_equal(v[:, :, k].T, pattern(k)) for k in range(8)),
              "sort: slices in position order, not file-name or InstanceNumber order")
        A = lps(aff)
        check(np.allclose(A[:3, 0], rowv * 0.8, atol=1e-5) and np.allclose(A[:3, 1], colv * 0.5, atol=1e-5)
              and np.allclose(A[:3, 2], nrm * 2.5, atol=1e-5) and np.allclose(A[:3, 3], [10, -20, 30], atol=1e-4),
              "sort: ijk_to_lps from IOP, PixelSpacing (row, column order) and the measured step")
        r = json.load(open(out + ".json"))
        check(r["series"]["instance_order_differs_from_position"], "sort: report notes InstanceNumber disagreed with position")

    # 2. A gap: refused by default, resampled by --spacing
    d = newdir("gap")
    for k in [0, 1, 2, 4, 5]:
        mkdcm(os.path.join(d, f"g{k}"), pattern(k), ipp=(0, 0, 3.0 * k))
    rc, err = run(d, "-o", os.path.join(TMP, "gap.nii"))
    check(rc == EXIT["SPACING"] and "slice steps" in err, f"gap: refused with TP_ESPACING ({err.strip()[:120]})")
    out = os.path.join(TMP, "gap_rs.nii")
    rc, err = run(d, "-o", out, "--spacing", "3", "--report", out + ".json")
    if check(rc == 0, f"gap: --spacing resamples ({err.strip()})"):
        v, aff = load(out)
        r = json.load(open(out + ".json"))
        # in-plane 0.8 x 0.5 mm resampled to 3 mm too; check along z at voxel (0, 0)
        check(v.shape[2] == 6 and r["geometry"]["spacing_resampled"] and r["geometry"]["nonuniform_spacing"],
              "gap: 6 uniform slices, reported as resampled")
        check(np.allclose(v[0, 0, :], [0, 100, 200, 300, 400, 500], atol=1e-3), "gap: missing slice linearly interpolated")

    # 3. Stacks: echoes, image types, acquisition numbers, temporal positions
    for key, tag, vr, vals in (("echo", "(0018,0086)", "IS", ["1", "2"]),
                               ("itype", "(0008,0008)", "CS", ["ORIGINAL\\PRIMARY\\M", "ORIGINAL\\PRIMARY\\P"]),
                               ("acq", "(0020,0012)", "IS", ["1", "2"]),
                               ("temporal", "(0020,0100)", "IS", ["1", "2"])):
        d = newdir("stack_" + key)
        for t, val in enumerate(vals):
            for k in range(4):
                mkdcm(os.path.join(d, f"s{t}{k}"), pattern(k, t), ipp=(0, 0, 2.0 * k),
                      extra={tag: (vr, f"[{val}]"), "(0020,0013)": ("IS", f"[{k * 2 + (1 - t)}]")})
        out = os.path.join(TMP, f"{key}.nii")
        rc, err = run(d, "-o", out, "--report", out + ".json")
        if check(rc == 0, f"stacks by {key}: converts ({err.strip()})"):
            v, _ = load(out)
            r = json.load(open(out + ".json"))
            check(v.shape == (5, 6, 4) and all(np.array_equal(v[:, :, k].T, pattern(k, 0)) for k in range(4)),
                  f"stacks by {key}: first stack loaded")
            check(r["stack_count"] == 2 and not r["stacks"][1]["loaded"], f"stacks by {key}: the second stack listed in the report")
        rc, err = run(d, "-o", out, "--all-stacks")
        if check(rc == 0, f"stacks by {key}: --all-stacks converts"):
            v, _ = load(out)
            check(v.shape == (5, 6, 4, 2) and all(np.array_equal(v[:, :, k, t].T, pattern(k, t)) for k in range(4) for t in range(2)),
                  f"stacks by {key}: --all-stacks 4-D in stack order")

    # 4. Gantry tilt: slices shifted along y by tan(15 deg) per mm of z
    d = newdir("tilt")
    tilt = np.radians(15)
    for k in range(5):
        mkdcm(os.path.join(d, f"t{k}"), pattern(k), ipp=(0, 2.0 * k * np.tan(tilt), 2.0 * k))
    out = os.path.join(TMP, "tilt.nii")
    rc, err = run(d, "-o", out, "--report", out + ".json")
    if check(rc == 0, f"tilt: converts ({err.strip()})"):
        r = json.load(open(out + ".json"))
        _, aff = load(out)
        check(r["geometry"]["gantry_tilt"] and abs(r["geometry"]["tilt_degrees"] - 15) < 0.01,
              f"tilt: detected and reported ({r['geometry']['tilt_degrees']:.3f} deg)")
        check(np.allclose(lps(aff)[:3, 2], [0, 2 * np.tan(tilt), 2], atol=1e-5), "tilt: exact sheared k column")

    # 5. Pixel formats: MONOCHROME1, signed/unsigned, 8/16 bits, BitsStored 12 with junk bits
    cases = []
    base = pattern(0)
    cases.append(("u16", dict(bits=16), base * 50, base * 50))
    cases.append(("s16", dict(bits=16, signed=1), base * 50 - 30000, base * 50 - 30000))
    cases.append(("u8", dict(bits=8), base % 256, base % 256))
    cases.append(("s8", dict(bits=8, signed=1), (base % 256) - 128, (base % 256) - 128))
    cases.append(("mono1", dict(bits=16, stored=12, photometric="MONOCHROME1"), base, 4095 - base))
    cases.append(("mono1-rescaled", dict(bits=16, stored=12, photometric="MONOCHROME1",
                                         extra={"(0028,1052)": ("DS", "[-1024]"), "(0028,1053)": ("DS", "[1]")}), base, base - 1024.0))
    cases.append(("rescale", dict(bits=16, extra={"(0028,1052)": ("DS", "[-10.5]"), "(0028,1053)": ("DS", "[0.25]")}), base, base * 0.25 - 10.5))
    # 12 bits stored, junk (an overlay) in bits 12..15: must be masked off
    junk = (base.astype(np.uint16) | 0xA000).astype("<u2").tobytes()
    cases.append(("u12-junk", dict(bits=16, stored=12, raw_words=junk), base, base))
    # signed 12-bit: 0xFFF is -1, 0x800 is -2048
    s12 = np.where(base % 2 == 0, -base, base)
    cases.append(("s12", dict(bits=16, stored=12, signed=1), s12, s12))
    for name, kw, stored_vals, expect in cases:
        d = newdir("px_" + name)
        mkdcm(os.path.join(d, "a"), stored_vals, ipp=(0, 0, 0), **kw)
        mkdcm(os.path.join(d, "b"), stored_vals, ipp=(0, 0, 1), **kw)
        out = os.path.join(TMP, name + ".nii")
        rc, err = run(d, "-o", out)
        if check(rc == 0, f"pixels {name}: converts ({err.strip()})"):
            v, _ = load(out)
            check(np.allclose(v[:, :, 0].T, expect, atol=1e-6) and np.allclose(v[:, :, 1].T, expect, atol=1e-6),
                  f"pixels {name}: values as expected")
            dt = nb.load(out).get_data_dtype()
            integral = np.allclose(expect, np.round(expect)) and np.abs(expect).max() < 32768
            check((dt == np.int16) == integral, f"pixels {name}: written as {dt} ({'int16' if integral else 'float32'} expected)")

    # 6. Compressed copies (RLE, JPEG-LS) of a 12-bit series decode to the same values
    d = newdir("codec_src")
    for k in range(3):
        mkdcm(os.path.join(d, f"c{k}"), pattern(k) * 7, ipp=(0, 0, 1.5 * k), stored=12)
    ref = os.path.join(TMP, "codec_ref.nii")
    check(run(d, "-o", ref)[0] == 0, "codec: uncompressed 12-bit source converts")
    for tool, name in (("dcmcrle", "rle"), ("dcmcjpls", "jpegls")):
        dd = newdir("codec_" + name)
        for k in range(3):
            subprocess.run([tool, os.path.join(d, f"c{k}"), os.path.join(dd, f"c{k}")], check=True)
        out = os.path.join(TMP, f"codec_{name}.nii")
        rc, err = run(dd, "-o", out)
        check(rc == 0 and np.array_equal(load(out)[0], load(ref)[0]), f"codec: {name} copy identical ({err.strip()})")

    # 7. Multi-frame: classic (one IPP + spacing) and enhanced (per-frame positions)
    d = newdir("mf_classic")
    frames = np.stack([pattern(k) for k in range(4)])
    mkdcm(os.path.join(d, "mf"), frames, frames=4, ipp=(5, 5, 5), extra={"(0018,0088)": ("DS", "[2.5]")})
    out = os.path.join(TMP, "mf_classic.nii")
    rc, err = run(d, "-o", out)
    if check(rc == 0, f"multi-frame classic: converts ({err.strip()})"):
        v, aff = load(out)
        check(v.shape == (5, 6, 4) and all(np.array_equal(v[:, :, k].T, pattern(k)) for k in range(4))
              and np.allclose(lps(aff)[:3, 2], [0, 0, 2.5]), "multi-frame classic: 4 frames stacked along the normal")
    d = newdir("mf_enhanced")
    perm = [2, 0, 3, 1]  # frames stored out of position order
    items = "".join(f"(fffe,e000) na (Item)\n(0020,9113) SQ (Sequence)\n(fffe,e000) na (Item)\n(0020,0032) DS [0\\0\\{3.0 * p}]\n"
                    f"(fffe,e00d) na (ItemDelimitationItem)\n(fffe,e0dd) na (SequenceDelimitationItem)\n(fffe,e00d) na (ItemDelimitationItem)\n"
                    for p in perm)
    seq = "(5200,9230) SQ (Sequence)\n" + items + "(fffe,e0dd) na (SequenceDelimitationItem)"
    frames = np.stack([pattern(p) for p in perm])
    mkdcm(os.path.join(d, "mf"), frames, frames=4, extra={"(5200,9230)": ("SQ", seq)})
    out = os.path.join(TMP, "mf_enhanced.nii")
    rc, err = run(d, "-o", out)
    if check(rc == 0, f"multi-frame enhanced: converts ({err.strip()})"):
        v, aff = load(out)
        check(v.shape == (5, 6, 4) and all(np.array_equal(v[:, :, k].T, pattern(k)) for k in range(4))
              and np.allclose(lps(aff)[:3, 2], [0, 0, 3]), "multi-frame enhanced: frames sorted by their own positions")

    # enhanced multi-frame with a Rescale per frame (applied frame by frame) and with a frame in
    # another orientation (refused)
    def enhanced(path, frames_px, positions, rescale=None, iops=None):
        items = ""
        for n, z in enumerate(positions):
            items += "(fffe,e000) na (Item)\n(0020,9113) SQ (Sequence)\n(fffe,e000) na (Item)\n"
            items += f"(0020,0032) DS [0\\0\\{z}]\n(fffe,e00d) na (ItemDelimitationItem)\n(fffe,e0dd) na (SequenceDelimitationItem)\n"
            if iops:
                items += "(0020,9116) SQ (Sequence)\n(fffe,e000) na (Item)\n"
                items += f"(0020,0037) DS [{ds(iops[n])}]\n(fffe,e00d) na (ItemDelimitationItem)\n(fffe,e0dd) na (SequenceDelimitationItem)\n"
            if rescale:
                sl, ic = rescale[n]
                items += "(0028,9145) SQ (Sequence)\n(fffe,e000) na (Item)\n"
                items += f"(0028,1052) DS [{ic}]\n(0028,1053) DS [{sl}]\n(fffe,e00d) na (ItemDelimitationItem)\n(fffe,e0dd) na (SequenceDelimitationItem)\n"
            items += "(fffe,e00d) na (ItemDelimitationItem)\n"
        seq = "(5200,9230) SQ (Sequence)\n" + items + "(fffe,e0dd) na (SequenceDelimitationItem)"
        mkdcm(path, np.stack(frames_px), frames=len(positions), extra={"(5200,9230)": ("SQ", seq)})
    d = newdir("mf_rescale")
    resc = [(1, 0), (2, -5), (1, 10), (3, 0)]
    enhanced(os.path.join(d, "mf"), [pattern(p) for p in perm], [3.0 * p for p in perm], rescale=[resc[p] for p in perm])
    out = os.path.join(TMP, "mf_rescale.nii")
    rc, err = run(d, "-o", out)
    if check(rc == 0, f"multi-frame per-frame Rescale: converts ({err.strip()})"):
        v, _ = load(out)
        check(all(np.array_equal(v[:, :, k].T, pattern(k) * resc[k][0] + resc[k][1]) for k in range(4)),
              "multi-frame per-frame Rescale: each frame rescaled with its own slope/intercept")
    d = newdir("mf_orient")
    enhanced(os.path.join(d, "mf"), [pattern(p) for p in range(3)], [0, 3, 6],
             iops=[(1, 0, 0, 0, 1, 0), (1, 0, 0, 0, 1, 0), (0, 1, 0, 0, 0, -1)])
    rc, err = run(d, "-o", os.path.join(TMP, "x.nii"))
    check(rc == EXIT["SERIES"] and "orientation" in err, f"multi-frame with a frame in another orientation: TP_ESERIES ({err.strip()[:90]})")

    # 8. Refusals, each with its code from proto/errors.def
    d = newdir("mixed")
    mkdcm(os.path.join(d, "a"), pattern(0), ipp=(0, 0, 0))
    mkdcm(os.path.join(d, "b"), pattern(1), ipp=(0, 0, 1), series="1.2.826.0.1.3680043.10.1001.9.2")
    rc, err = run(d, "-o", os.path.join(TMP, "x.nii"))
    check(rc == EXIT["SERIES"] and "holds 2 series" in err and "1.2.826.0.1.3680043.10.1001.9.2" in err,
          f"mixed series refused with TP_ESERIES, both listed ({err.strip()[:100]})")
    d = newdir("noiop")
    mkdcm(os.path.join(d, "a"), pattern(0), omit=("(0020,0037)",))
    rc, err = run(d, "-o", os.path.join(TMP, "x.nii"))
    check(rc == EXIT["GEOMETRY"] and "ImageOrientationPatient" in err, f"missing IOP refused with TP_EGEOMETRY ({err.strip()[:100]})")
    d = newdir("dup")
    mkdcm(os.path.join(d, "a"), pattern(0), ipp=(0, 0, 0))
    mkdcm(os.path.join(d, "b"), pattern(1), ipp=(0, 0, 0))
    rc, err = run(d, "-o", os.path.join(TMP, "x.nii"), "--report", os.path.join(TMP, "dup.json"))
    r = json.load(open(os.path.join(TMP, "dup.json"))) if rc == 0 else {}
    check(rc == 0 and r["stack_count"] == 2 and r["geometry"]["dim"][2] == 1,
          "two images at one position, no attribute apart: split by InstanceNumber order into 2 reported stacks")
    # the same instance twice (the directory and one of its files): read once
    g = os.path.join(TMP, "gap")
    rc, err = run(os.path.join(TMP, "sort"), os.path.join(TMP, "sort", sorted(os.listdir(os.path.join(TMP, "sort")))[0]),
                  "-o", os.path.join(TMP, "x.nii"), "--report", os.path.join(TMP, "dupsop.json"))
    r = json.load(open(os.path.join(TMP, "dupsop.json"))) if rc == 0 else {}
    check(rc == 0 and r["series"]["duplicate_instances_dropped"] == 1 and r["stack_count"] == 1 and r["geometry"]["dim"][2] == 8,
          f"an instance given twice is read once ({err.strip()[:80]})")
    d2 = newdir("orient")
    mkdcm(os.path.join(d2, "a"), pattern(0), ipp=(0, 0, 0))
    mkdcm(os.path.join(d2, "b"), pattern(1), ipp=(0, 0, 1), iop=(0, 1, 0, 0, 0, -1))
    rc, err = run(d2, "-o", os.path.join(TMP, "x.nii"))
    check(rc == EXIT["SERIES"] and "orientation" in err, f"two orientations refused with TP_ESERIES ({err.strip()[:100]})")
    txt = os.path.join(TMP, "notes.txt")
    open(txt, "w").write("not an image\n")
    rc, err = run(txt, "-o", os.path.join(TMP, "x.nii"))
    check(rc == EXIT["NOTDICOM"], f"a text file named explicitly: TP_ENOTDICOM ({err.strip()[:100]})")
    d = newdir("readme")
    shutil.copy(txt, os.path.join(d, "README"))
    mkdcm(os.path.join(d, "a"), pattern(0), ipp=(0, 0, 0))
    rc, err = run(d, "-o", os.path.join(TMP, "x.nii"), "--report", os.path.join(TMP, "readme.json"))
    check(rc == 0 and json.load(open(os.path.join(TMP, "readme.json")))["series"]["skipped_non_dicom"] == 1,
          "a README inside the series directory is skipped and counted")
    # Pixel Data with another VR (found by the fuzzer: OL made DCMTK build a non-pixel element)
    blob = open(os.path.join(TMP, "px_u16", "a"), "rb").read()
    bad = os.path.join(TMP, "pixel-ol.dcm")
    open(bad, "wb").write(blob.replace(b"\xe0\x7f\x10\x00OW", b"\xe0\x7f\x10\x00OL"))
    rc, err = run(bad, "-o", os.path.join(TMP, "x.nii"))
    check(rc == EXIT["PIXEL"] and "VR OL" in err, f"Pixel Data with VR OL: TP_EPIXEL ({err.strip()[:100]})")
    src = os.path.join(TMP, "sort")
    f0 = sorted(os.listdir(src))[0]
    blob = open(os.path.join(src, f0), "rb").read()
    for cut in (len(blob) - 7, len(blob) - 40):
        bad = os.path.join(TMP, f"trunc{cut}.dcm")
        open(bad, "wb").write(blob[:cut])
        rc, err = run(bad, "-o", os.path.join(TMP, "x.nii"))
        check(rc == EXIT["PIXEL"], f"truncated pixel data ({len(blob) - cut} bytes short): TP_EPIXEL ({err.strip()[:100]})")

    # 9. The header parsed up to group 0029 and the Pixel Data found at the end of the file
    #    (classic single-frame images), and each case that must fall back to the whole parse
    vendor = {"(0029,0010)": ("LO", "[SIEMENS CSA HEADER]"), "(0029,1008)": ("CS", "[IMAGE NUM 4]"),
              "(0040,0244)": ("DA", "[20200101]"), "(0043,0010)": ("LO", "[GEMS_PARM_01]"),
              "(0043,1001)": ("SS", "5"), "(0043,1002)": ("SS", "7\\8")}
    cases = {
        "vendor groups after 0028": dict(extra=vendor),
        "implicit VR little endian": dict(extra=vendor, xfer="+ti"),
        "odd 8-bit size, padded": dict(bits=8, rows=5, cols=5),
        "trailing padding after Pixel Data (falls back)": dict(extra={"(fffc,fffc)": ("OB", "00\\00\\00\\00")}),
        "Pixel Data longer than the image (falls back)": dict(extra_bytes=4),
        "NumberOfFrames 1 (falls back)": dict(extra={"(0028,0008)": ("IS", "[1]")}),
    }
    tail_dirs = {}
    for n, (name, c) in enumerate(cases.items()):
        d = tail_dirs[name] = newdir(f"tail{n}")
        rows, cols = c.get("rows", 6), c.get("cols", 5)
        for k in range(3):
            px = pattern(k, rows=rows, cols=cols) % (256 if c.get("bits") == 8 else 65536)
            raw = None
            if c.get("extra_bytes"):
                raw = px.astype("<u2").tobytes() + b"\x01\x02" * (c["extra_bytes"] // 2)
            mkdcm(os.path.join(d, f"f{k}"), px, ipp=(0, 0, 2.0 * k), bits=c.get("bits", 16), extra=c.get("extra"),
                  raw_words=raw, xfer=c.get("xfer", "+te"))
        out = os.path.join(TMP, "tail.nii")
        rc, err = run(d, "-o", out)
        if check(rc == 0, f"{name}: converts ({err.strip()[:100]})"):
            v, _ = load(out)
            want = [pattern(k, rows=rows, cols=cols) % (256 if c.get("bits") == 8 else 65536) for k in range(3)]
            check(v.shape == (cols, rows, 3) and all(np.array_equal(v[:, :, k].T, want[k]) for k in range(3)),
                  f"{name}: every voxel as stored")
    # a truncated copy of a file the fast path takes: the whole parse then refuses it, as before
    blob = open(os.path.join(tail_dirs["vendor groups after 0028"], "f0"), "rb").read()
    bad = os.path.join(TMP, "tail_trunc.dcm")
    open(bad, "wb").write(blob[:-1])
    rc, err = run(bad, "-o", os.path.join(TMP, "x.nii"))
    check(rc == EXIT["PIXEL"], f"a classic image one byte short: TP_EPIXEL ({err.strip()[:100]})")
finally:
    shutil.rmtree(TMP, ignore_errors=True)

print(f"{len(failures)} failure(s)")
sys.exit(1 if failures else 0)
