#!/usr/bin/python3
"""docs/configuration.md cannot drift from server/cfg.c: every key of cfg.c's keys[] table (the one
table that drives the JSON keys and the flags) has a row in the page's table with the same flag,
every row of that table is a real key, and each default the page gives is the value
deploy/tetrapacs.json holds for that key (the file holds the built-in defaults). Fails naming each
missing, extra or differing key.

Usage: docs_config.py [CFG_C [DOC_MD [DEFAULTS_JSON]]] (the repository's files by default)."""
import json
import os
import re
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tplib import ROOT, check, failures  # noqa: E402

cfg_c = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "server", "cfg.c")
doc_md = sys.argv[2] if len(sys.argv) > 2 else os.path.join(ROOT, "docs", "configuration.md")
defaults = sys.argv[3] if len(sys.argv) > 3 else os.path.join(ROOT, "deploy", "tetrapacs.json")


def cfg_keys(path):
    """{json key: flag} from the initialisers of `static const struct key keys[] = { ... };`"""
    src = open(path).read()
    src = re.sub(r"/\*.*?\*/", "", src, flags=re.S)
    src = re.sub(r"//[^\n]*", "", src)
    m = re.search(r"\bkeys\s*\[\s*\]\s*=\s*\{(.*?)\n\s*\}\s*;", src, re.S)
    if not m:
        sys.exit("FAIL: no keys[] table found in %s" % path)
    rows = re.findall(r'\{\s*"([A-Za-z0-9_]+)"\s*,\s*"(--[A-Za-z0-9-]+)"', m.group(1))
    if not rows:
        sys.exit("FAIL: keys[] in %s has no {\"key\", \"--flag\", ...} entries" % path)
    return dict(rows)


def doc_rows(path):
    """[(key, flag, default cell)] from the table whose header starts with | key | flag |"""
    rows, in_table = [], False
    for line in open(path):
        cells = [c.strip() for c in line.strip().strip("|").split("|")] if line.startswith("|") else None
        if cells is None:
            in_table = False
            continue
        if cells[:2] == ["key", "flag"]:
            in_table, header = True, cells
            continue
        if not in_table or set(line.strip()) <= set("|-: "):
            continue
        # a \| inside a cell (keep\|replace) is not a column separator
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]
        row = dict(zip(header, cells))
        key = re.fullmatch(r"`([^`]+)`", row.get("key", ""))
        flag = re.match(r"`(--[A-Za-z0-9-]+)", row.get("flag", ""))
        rows.append((key.group(1) if key else row.get("key", ""), flag.group(1) if flag else None,
                     row.get("default", "")))
    return rows


keys = cfg_keys(cfg_c)
rows = doc_rows(doc_md)
check(rows, "%s has a table with the columns | key | flag | ..." % doc_md)
doc = {}
for key, flag, default in rows:
    check(key not in doc, "key %s has one row only in %s" % (key, doc_md))
    doc[key] = (flag, default)

for key, flag in keys.items():
    if check(key in doc, "key %s (flag %s) of %s is in %s" % (key, flag, cfg_c, doc_md)):
        check(doc[key][0] == flag, "key %s: the page's flag %s is cfg.c's %s" % (key, doc[key][0], flag))
for key in doc:
    check(key in keys, "row %s of %s is a key of %s's keys[]" % (key, doc_md, cfg_c))

if os.path.exists(defaults):
    values = json.load(open(defaults))
    for key, value in values.items():
        if key not in doc:
            check(False, "key %s of %s is in %s" % (key, defaults, doc_md))
            continue
        lit = re.fullmatch(r"`([^`]*)`", doc[key][1])
        if check(lit, "key %s: the page's default is one JSON literal in backticks (%s)" % (key, doc[key][1])):
            try:
                ok = json.loads(lit.group(1)) == value
            except ValueError:
                ok = False
            check(ok, "key %s: the page's default %s is %s's %s" % (key, lit.group(1), defaults, json.dumps(value)))

print("%d keys in %s, %d rows in %s" % (len(keys), os.path.relpath(cfg_c, ROOT), len(doc), os.path.relpath(doc_md, ROOT)))
sys.exit(1 if failures else 0)
