"""dcm_compare.py PAIRS: do pairs of DICOM files hold the same dataset? (ingestion tests' helper)

PAIRS is a text file, one "SENT STORED" pair of paths a line. Both sides are dumped in full by
DCMTK's dcmdump (+L: every value; +W: pixel data and each JPEG fragment compared by their bytes'
SHA-256; one process per side, for speed) and each pair's data set is compared line by line, along with the transfer syntax of the
meta header. The rest of the meta header (implementation UIDs, source AE title) may differ, and so
may the encoding of lengths that do not change content: group lengths, explicit vs undefined
sequence and item lengths (with their delimitation items). Prints one line per differing pair and
exits 1 if any; else prints "dcm_compare: N pairs equal".

dcm_compare.py --tags FILE...: prints "FILE SOPInstanceUID TransferSyntaxUID Rows Columns
ImagePositionPatient" a line for each FILE (top-level values; "-" when absent), in one dcmdump.
"""
import hashlib
import os
import re
import subprocess
import sys
import tempfile

LEN_NOISE = re.compile(r"^\s*\((fffe,e00d|fffe,e0dd|[0-9a-f]{4},0000)\)")


def dump(paths, full=True):
    """(transfer syntax, normalized data-set lines) per path. full: every value, and pixel data
    (native or each encapsulated fragment) as the SHA-256 of its bytes, written by dcmdump +W."""
    with tempfile.TemporaryDirectory(prefix="dcm_compare.") as raw:
        if full:
            names = [os.path.basename(p) for p in paths]
            if len(set(names)) != len(names):
                sys.exit("dcm_compare: file names must be unique on each side (dcmdump +W names by them)")
            opts = ["+L", "+W", raw]
        else:
            opts = ["-M"]
        proc = subprocess.run(
            ["dcmdump", "-q", "-Un"] + opts + paths, check=False, capture_output=True, text=True, errors="replace"
        )
        if proc.returncode != 0:  # a file dcmdump could not read whole
            sys.exit("dcm_compare: dcmdump failed (exit %d) on one of %d files: %s"
                     % (proc.returncode, len(paths), proc.stderr.strip()[:300]))
        out = proc.stdout

        def pixel_hash(m):
            with open(m.group(1), "rb") as f:
                return "=<%d bytes sha256 %s>" % (os.fstat(f.fileno()).st_size, hashlib.sha256(f.read()).hexdigest())

        blocks = out.split("# Dicom-File-Format\n")[1:]
        if len(blocks) != len(paths):
            sys.exit("dcm_compare: dcmdump read %d of %d files" % (len(blocks), len(paths)))
        result = []
        for b in blocks:
            meta, _, data = b.partition("# Dicom-Data-Set\n")
            ts = re.search(r"^\(0002,0010\) UI \[([^\]]*)\]", meta, re.M)
            lines = []
            for line in data.splitlines():
                if not line.strip() or line.startswith("# Used TransferSyntax") or LEN_NOISE.match(line):
                    continue
                if re.match(r"^\s*\([0-9a-f]{4},[0-9a-f]{4}\) (SQ|na) ", line):
                    line = line.split("#")[0].replace("explicit length", "length").replace("undefined length", "length")
                if full:
                    line = re.sub(r"=(%s/\S+\.raw)" % re.escape(raw), pixel_hash, line)
                lines.append(re.sub(r"\s+#", " #", line.rstrip()))  # padding follows value length
            result.append((ts.group(1) if ts else None, lines))
        return result


def top_value(lines, tag):
    for line in lines:
        m = re.match(r"^\(%s\) [A-Z]{2} (\[([^\]]*)\]|([-0-9.]+) )" % tag, line)
        if m:
            return m.group(2) if m.group(2) is not None else m.group(3)
    return "-"


def tags(paths):
    for p, (ts, lines) in zip(paths, dump(paths, full=False)):
        vals = [top_value(lines, t) for t in ("0008,0018", "0028,0010", "0028,0011", "0020,0032")]
        print(p, vals[0], ts or "-", vals[1], vals[2], vals[3] or "-")
    return 0


def main():
    if len(sys.argv) > 2 and sys.argv[1] == "--tags":
        return tags(sys.argv[2:])
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    pairs = [l.split() for l in open(sys.argv[1]) if l.strip()]
    a = dump([p[0] for p in pairs])
    b = dump([p[1] for p in pairs])
    bad = 0
    for (sent, stored), (ts_a, la), (ts_b, lb) in zip(pairs, a, b):
        if ts_a != ts_b:
            print("dcm_compare: %s: transfer syntax %s, stored %s has %s" % (sent, ts_a, stored, ts_b))
            bad += 1
        elif la != lb:
            i = next((k for k in range(min(len(la), len(lb))) if la[k] != lb[k]), min(len(la), len(lb)))
            what = lambda l: (l[i][:120] if i < len(l) else "(end)")
            print("dcm_compare: %s differs from %s at line %d: %r vs %r" % (sent, stored, i, what(la), what(lb)))
            bad += 1
    if bad:
        return 1
    print("dcm_compare: %d pairs equal" % len(pairs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
