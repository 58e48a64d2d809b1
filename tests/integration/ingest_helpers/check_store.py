"""check_store.py DATA [--allow-nonempty-tmp]: is a tetrapacs data directory consistent?

Used by the ingestion tests (tests/integration/ingest_*.sh through tp_check_store in tests/lib.sh).
Checks, and prints every violation before failing (exit 1):
  - PRAGMA integrity_check of DATA/index.sqlite answers ok;
  - every instances row: its path is dicom/<study_uid>/<series_uid>/<sop_uid>.dcm (or <sop_uid>.r.dcm,
    the other name a replacement takes) of its own rows,
    resolves inside DATA, exists, has the indexed size and content hash (hex: XXH3-128, 32 digits;
    SHA-256, 64 digits, in rows of an index of schema version 1);
  - every file under DATA/dicom is indexed (no orphans), and nothing else sits there;
  - series.instance_count equals the number of its instance rows;
  - DATA/tmp exists and is empty (unless --allow-nonempty-tmp).
Prints "check_store: N instances consistent" on success.
"""
import hashlib
import xxhash
import os
import sqlite3
import sys


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    allow_tmp = "--allow-nonempty-tmp" in sys.argv
    if len(args) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    data = os.path.realpath(args[0])
    errors = []
    db = sqlite3.connect("file:%s?mode=ro" % os.path.join(data, "index.sqlite"), uri=True)
    ic = db.execute("PRAGMA integrity_check").fetchall()
    if ic != [("ok",)]:
        errors.append("integrity_check: %r" % (ic,))
    rows = db.execute(
        "SELECT i.sop_uid, i.path, i.size, i.hash, se.series_uid, st.study_uid "
        "FROM instances i JOIN series se ON se.pk = i.series_pk JOIN studies st ON st.pk = se.study_pk"
    ).fetchall()
    n_inst = db.execute("SELECT count(*) FROM instances").fetchone()[0]
    if n_inst != len(rows):
        errors.append("%d instance rows but %d join to a series and a study" % (n_inst, len(rows)))
    for sid, cnt, real in db.execute(
        "SELECT se.series_uid, se.instance_count, (SELECT count(*) FROM instances i "
        "WHERE i.series_pk = se.pk) FROM series se"
    ):
        if cnt != real:
            errors.append("series %s: instance_count %d but %d rows" % (sid, cnt, real))
    indexed = set()
    for sop, path, size, digest, series, study in rows:
        want = "dicom/%s/%s/%s.dcm" % (study, series, sop)
        alt = "dicom/%s/%s/%s.r.dcm" % (study, series, sop)  # a replacement's other name
        if path not in (want, alt):
            errors.append("%s: path %r, expected %r or %r" % (sop, path, want, alt))
        full = os.path.realpath(os.path.join(data, path))
        if not full.startswith(data + os.sep):
            errors.append("%s: path %r leaves the data directory" % (sop, path))
            continue
        indexed.add(full)
        if not os.path.isfile(full):
            errors.append("%s: file %s missing" % (sop, path))
            continue
        st = os.stat(full)
        if st.st_size != size:
            errors.append("%s: size %d on disk, %d indexed" % (sop, st.st_size, size))
        with open(full, "rb") as f:
            body = f.read()
        digest = (digest or "").lower()
        kind, h = ("sha256", hashlib.sha256(body).hexdigest()) if len(digest) == 64 else \
            ("xxh3-128", xxhash.xxh3_128_hexdigest(body))
        if h != digest:
            errors.append("%s: %s %s on disk, %s indexed" % (sop, kind, h, digest))
    for root, _dirs, files in os.walk(os.path.join(data, "dicom")):
        for name in files:
            full = os.path.realpath(os.path.join(root, name))
            if full not in indexed:
                errors.append("orphan file %s (no index row)" % os.path.relpath(full, data))
    tmp = os.path.join(data, "tmp")
    if not os.path.isdir(tmp):
        errors.append("tmp/ does not exist")
    elif not allow_tmp and os.listdir(tmp):
        errors.append("tmp/ not empty: %s" % sorted(os.listdir(tmp))[:10])
    for e in errors:
        print("check_store: " + e, file=sys.stderr)
    if errors:
        return 1
    print("check_store: %d instances consistent" % len(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
