"""Shared by the Python tests in tests/data (not a test itself): where the build, the worker and
the shared data are (TP_ROOT, TP_BUILD, TP_SHARED as tests/run.sh sets them), the exit status of
each TP_E* code from proto/errors.def, and the one check() that prints ok/FAIL and records the
failures the script exits on."""
import os

ROOT = os.environ.get("TP_ROOT", os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUILD = os.environ.get("TP_BUILD", "build")
if not os.path.isabs(BUILD):
    BUILD = os.path.join(ROOT, BUILD)
SHARED = os.environ.get("TP_SHARED", os.path.join(ROOT, "..", "shared", "data"))
WORKER = os.path.join(BUILD, "bin", "tetrapacs-worker")

EXIT = {}
for line in open(os.path.join(ROOT, "proto", "errors.def")):
    if line.startswith("TP_ERR("):
        f = [x.strip() for x in line[7:].split(",")]
        EXIT[f[0]] = int(f[2])

failures = []


def check(cond, what):
    print(("ok:   " if cond else "FAIL: ") + what, flush=True)
    if not cond:
        failures.append(what)
    return cond
