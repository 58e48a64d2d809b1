#!/usr/bin/python3
"""docs/architecture.md's source map cannot drift from the tree: every file under proto/, server/,
worker/ and tests/unit/ has its line in the map (the section `### server/` names server/ files
relative to server/, and so on; `x.c/.h` names x.c and x.h), and every file the map names under
any of its sections (tests/ included) exists. A file named twice is a failure too.

For each file without a line the failure gives the line to add, its description taken from the
first sentence of the file's opening comment, so that a new module is mapped by copying that line
under its section (and shortening it where it is long).

Which files count: those git tracks or would track (untracked and not ignored), as they are in the
working tree; outside a git checkout every file but hidden ones and build products.

Usage: docs_map.py [DOC_MD] (docs/architecture.md by default); --suggest prints only the lines to
add, one section after another."""
import os
import re
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from tplib import ROOT, failures  # noqa: E402

args = [a for a in sys.argv[1:] if a != "--suggest"]
SUGGEST = "--suggest" in sys.argv[1:]
doc_md = os.path.abspath(args[0]) if args else os.path.join(ROOT, "docs", "architecture.md")
DOC = os.path.relpath(doc_md, ROOT) if doc_md.startswith(os.path.abspath(ROOT) + os.sep) else doc_md
COMPLETE = ["proto", "server", "worker", "tests/unit"]   # every file here needs a line


def check(cond, what):
    """records and prints a failure; silent when cond holds (a passing map is one summary line)"""
    if not cond:
        print("FAIL: " + what, flush=True)
        failures.append(what)
    return cond


JUNK = re.compile(r"(^\.|~$|\.(o|d|swp|swo|orig|rej|tmp|pyc)$)")


def expand(name):
    """`tp_err.c/.h` -> [tp_err.c, tp_err.h]; `dicom/dcm.cc/.h` -> [dicom/dcm.cc, dicom/dcm.h]"""
    m = re.fullmatch(r"(.*?)((?:/\.[A-Za-z0-9]+)+)", name)
    if not m:
        return [name]
    base, extra = m.group(1), m.group(2).split("/")[1:]
    stem = re.sub(r"\.[A-Za-z0-9]+$", "", base)
    return [base] + [stem + e for e in extra]


def map_rows(path):
    """[(section dir, file path relative to ROOT, description, line number)] of the source map"""
    rows, section, in_map = [], None, False
    for n, line in enumerate(open(path), 1):
        if line.startswith("## "):
            in_map = line.strip() == "## Source map"
            continue
        if not in_map:
            continue
        if line.startswith("### "):
            m = re.match(r"###\s+`?([A-Za-z0-9_./-]+/)", line)
            section = m.group(1).rstrip("/") if m else None
            check(section, "%s:%d: a source map section names its directory (### dir/ ...)" % (path, n))
            continue
        if not line.startswith("|") or section is None:
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] == "file" or set(line.strip()) <= set("|-: "):
            continue
        m = re.fullmatch(r"`([^`]+)`", cells[0])
        if not check(m, "%s:%d: the first cell is one file name in backticks (%s)" % (path, n, cells[0])):
            continue
        desc = cells[1] if len(cells) > 1 else ""
        check(desc, "%s:%d: `%s` has a description" % (path, n, m.group(1)))
        for f in expand(m.group(1)):
            rows.append((section, os.path.normpath(os.path.join(section, f)), desc, n))
    return rows


def tree_files(dirs):
    """the files below dirs (relative to ROOT) that belong to the repository"""
    try:
        out = subprocess.run(["git", "-C", ROOT, "ls-files", "--cached", "--others", "--exclude-standard",
                              "-z", "--"] + dirs, capture_output=True, check=True).stdout.decode()
        files = {f for f in out.split("\0") if f}
    except (OSError, subprocess.CalledProcessError):
        files = set()
        for d in dirs:
            for top, subdirs, names in os.walk(os.path.join(ROOT, d)):
                subdirs[:] = [s for s in subdirs if not s.startswith(".")]
                files |= {os.path.relpath(os.path.join(top, x), ROOT) for x in names}
    return sorted(f for f in files if os.path.isfile(os.path.join(ROOT, f))
                  and not JUNK.search(os.path.basename(f)))


def opening_comment(path):
    """the first sentence of a file's opening comment ('' when it has none)"""
    try:
        text = open(os.path.join(ROOT, path), errors="replace").read(8000)
    except OSError:
        return ""
    body = ""
    if re.search(r"\.(c|cc|h)$", path):
        pos = 0
        while True:   # the leading comment blocks, past a "needs: shared-data" line
            m = re.compile(r"\s*/\*(.*?)\*/", re.S).match(text, pos)
            if not m:
                break
            part = re.sub(r"^\s*\*+ ?", "", m.group(1), flags=re.M)
            if not part.strip().startswith("needs:"):
                body = part
                break
            pos = m.end()
    elif path.endswith(".py"):
        m = re.match(r'(?:#![^\n]*\n)?(?:\s*#[^\n]*\n)*\s*(?:"""|\'\'\')(.*?)(?:"""|\'\'\')', text, re.S)
        body = m.group(1) if m else ""
    if not body:   # shell, yaml and the like: the leading # lines
        lines = text.splitlines()
        if lines and lines[0].startswith("#!"):
            lines = lines[1:]
        keep = []
        for ln in lines:
            if not ln.startswith("#"):
                break
            if not ln.lstrip("# ").startswith("needs:"):
                keep.append(ln.lstrip("#").strip())
        body = " ".join(keep)
    body = " ".join(body.split())
    stem = re.sub(r"\..*$", "", os.path.basename(path))
    body = re.sub(r"^%s(\.[a-z]+)?:\s*" % re.escape(stem), "", body)   # "idx: dispatch ..." -> "dispatch ..."
    body = re.sub(r"\s*\(see [A-Za-z0-9_./]+\.h\)", "", body)   # the pointer to its own header
    m = re.match(r"(.+?[.;])(\s+[A-Z(`]|\s*$)", body)   # "eq. 26" does not end a sentence
    return (m.group(1).rstrip(".;") if m else body)[:200]


def section_of(path, sections):
    """the map section a file belongs under: the longest section directory that holds it"""
    best = None
    for s in sections:
        if path.startswith(s + "/") and (best is None or len(s) > len(best)):
            best = s
    return best


def suggestion(paths, section):
    """one map line for a module's missing files (x.c and x.h together as `x.c/.h`)"""
    rel = [os.path.relpath(p, section) for p in paths]
    src = [r for r in rel if not r.endswith(".h")] or rel
    name = src[0] + "".join("/" + os.path.splitext(r)[1] for r in rel if r != src[0])
    desc = ""
    for p in sorted(paths, key=lambda p: p.endswith(".h")):   # the .c's comment first
        desc = opening_comment(p)
        if desc:
            break
    return "| `%s` | %s |" % (name, desc or "(what it is)")


if not os.path.isfile(doc_md):
    sys.exit("FAIL: %s does not exist" % doc_md)
rows = map_rows(doc_md)
check(rows, "%s has a section `## Source map` with rows | `file` | what it is |" % doc_md)
named = {}
for section, path, desc, n in rows:
    if check(path not in named, "%s:%d names %s, which line %s names already"
             % (DOC, n, path, named.get(path, ("", 0))[1])):
        named[path] = (section, n)
    check(os.path.exists(os.path.join(ROOT, path)), "%s:%d (### %s/) names %s, which does not exist"
          % (DOC, n, section, path))

sections = sorted({s for s, _, _, _ in rows} | {"proto", "server", "worker", "tests"})
missing = [f for f in tree_files(COMPLETE) if f not in named]
groups = {}   # (section, module stem) -> files
for f in missing:
    sec = section_of(f, sections) or os.path.dirname(f)
    groups.setdefault((sec, re.sub(r"\.(c|cc|h)$", "", f)), []).append(f)
if SUGGEST:
    for sec in sorted({s for s, _ in groups}):
        print("### %s/" % sec)
        for key in sorted(k for k in groups if k[0] == sec):
            print(suggestion(groups[key], sec))
    sys.exit(0)
for (sec, _), files in sorted(groups.items()):
    check(False, "no line in %s's source map for %s; add under ### %s/:  %s"
          % (DOC, " and ".join(files), sec, suggestion(files, sec)))

print("%d files named in the map of %s, %d under %s without a line"
      % (len(named), DOC, len(missing), ", ".join(d + "/" for d in COMPLETE)))
sys.exit(1 if failures else 0)
