"""dataset_bytes.py STORED_DATA_DIR REFERENCE_DIR: are the datasets tetrapacsd stored byte for byte
the ones received? (ingestion tests' helper)

REFERENCE_DIR holds the same instances as received by DCMTK's `storescp --bit-preserving` from the
same sender (the bytes that were on the wire, behind a meta header). For every reference file, the
instance with the same SOP Instance UID (meta header (0002,0003)) is looked up in the index of
STORED_DATA_DIR (index.sqlite, instances.path) and the data set bytes of both files, everything
after the meta header, must be identical, as must the meta header's transfer syntax; the meta
headers' other elements (implementation UID, source AE title) may differ. Both files must be DICOM
Part 10 files (128-byte preamble, "DICM", meta group with its group length first). Prints one line
per difference and exits 1 if any (or if no pair was compared); else prints "dataset_bytes: N
instances byte-identical".
"""
import os
import sqlite3
import struct
import sys


def split(path):
    """(meta elements {tag: bytes}, data set bytes) of a Part 10 file (meta is explicit VR LE)."""
    with open(path, "rb") as f:
        b = f.read()
    if len(b) < 144 or b[128:132] != b"DICM":
        raise ValueError("%s: no DICM prefix" % path)
    if b[132:138] != b"\x02\x00\x00\x00UL":
        raise ValueError("%s: meta header does not start with its group length" % path)
    end = 144 + struct.unpack("<I", b[140:144])[0]
    meta, i = {}, 144
    while i < end:
        group, elem = struct.unpack("<HH", b[i:i + 4])
        vr = b[i + 4:i + 6]
        if vr in (b"OB", b"OW", b"OF", b"SQ", b"UT", b"UN"):
            n, i = struct.unpack("<I", b[i + 8:i + 12])[0], i + 12
        else:
            n, i = struct.unpack("<H", b[i + 6:i + 8])[0], i + 8
        meta[(group, elem)] = b[i:i + n].rstrip(b"\0 ")
        i += n
    return meta, b[end:]


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    data, ref = sys.argv[1], sys.argv[2]
    db = sqlite3.connect("file:%s?mode=ro" % os.path.join(data, "index.sqlite"), uri=True)
    rows = dict(db.execute("SELECT sop_uid, path FROM instances"))
    bad = n = 0
    for name in sorted(os.listdir(ref)):
        rmeta, rds = split(os.path.join(ref, name))
        sop = rmeta.get((2, 3), b"").decode()
        if sop not in rows:
            print("%s: SOP %s not in the index" % (name, sop))
            bad += 1
            continue
        smeta, sds = split(os.path.join(data, rows[sop]))
        n += 1
        if smeta.get((2, 0x10)) != rmeta.get((2, 0x10)):
            print("%s: transfer syntax %s stored, %s received" % (name, smeta.get((2, 0x10)), rmeta.get((2, 0x10))))
            bad += 1
        elif sds != rds:
            at = next((k for k in range(min(len(sds), len(rds))) if sds[k] != rds[k]), min(len(sds), len(rds)))
            print("%s: data set differs at byte %d (stored %d bytes, received %d)" % (name, at, len(sds), len(rds)))
            bad += 1
    if bad or n == 0:
        sys.exit(1)
    print("dataset_bytes: %d instances byte-identical" % n)


if __name__ == "__main__":
    main()
