"""Helper of tests/integration/api_contract.sh: proto/openapi.yaml against server/http.c and a
running tetrapacsd.

  contract.py routes OPENAPI HTTP_C
      The yaml is a well-formed contract (every $ref resolves, every schema compiles, every
      path parameter is declared, operationIds unique), and its set of (method, path) equals the
      route table routes[] of server/http.c (parsed with a regex), so that neither drifts.

  contract.py walk OPENAPI HTTP_C --base URL --data DIR --dicom-port N --ct UID --tiny UID
                   --seed X,Y,Z --late FILE [--token ADMIN --read-token READ]
      Calls every operation of the yaml on the real server in the situations it documents (see
      walk() below) and checks each answer: its status is the one the situation calls for and one
      the yaml lists for the operation (another method on a known path: 405 with Allow; no route:
      404), its JSON body validates against the yaml's schema for that status (OpenAPI 3.0's
      schemas turned into JSON Schema draft 4: `nullable` becomes "or null"), the documented
      headers are there (those marked required) and every documented header present validates
      against its schema, the Content-Type is one the status lists, a file's body is its
      Content-Length long, a 304 and every HEAD have no body. A POST body is also checked against
      the yaml's request schema: the server accepts what the schema accepts, and the bodies it
      refuses as invalid (invalid_body, invalid_params, unknown_profile) the schema refuses too.
      At the end every documented (operation, status) must have been seen, except those listed in
      UNPROVOKED with the reason the test cannot bring them about. With --token (a server with
      http_auth token) every request carries that admin token, and every operation whose
      security needs one is also called without a token and with an unknown one (401, with
      WWW-Authenticate) and, where it documents a 403, with the read token.

The CT (--ct) has been pushed and is stable, without jobs; --tiny is a one-instance series whose
stored file the test truncated (its jobs fail at once, TP_EPIXEL); --late is an instance of the CT
with a new SOP Instance UID, pushed late to make the CT receiving again and then its result stale.
"""
import argparse
import copy
import http.client
import json
import os
import re
import sqlite3
import subprocess
import sys
import time
import urllib.parse

import jsonschema
import yaml

METHODS = ("get", "put", "post", "delete", "patch", "head", "options", "trace")
FILE_TYPES = {"mask": "application/gzip", "mesh": "application/vnd.vtk.vtu", "volume": "application/gzip"}

# (operationId or "*", status): why the test does not bring it about. Everything else the yaml
# documents is called for.
UNPROVOKED = {
    ("*", "500"): "internal: out of memory (unsafe_path is provoked on the mask and the mesh)",
    ("getHealth", "503"): "an index that takes no writes (or whose counts fail)",
    ("postJob", "503"): "the job queue cannot be read",
    ("getResults", "503"): "the job queue cannot be read",
    ("listJobs", "503"): "the job queue cannot be read",
    ("getJob", "503"): "the job queue cannot be read",
    ("cancelJob", "503"): "the job queue cannot be read",
    ("listStudies", "503"): "the index cannot be read",
    ("getStudy", "503"): "the index cannot be read",
    ("listStudySeries", "503"): "the index cannot be read",
    ("getSeries", "503"): "the index or the job queue cannot be read",
    ("listInstances", "503"): "the index cannot be read",
    ("getInstance", "503"): "the index cannot be read",
    ("getReport", "503"): "the job queue cannot be read (result_replaced is provoked on the mask and the mesh)",
    ("getMetrics", "401"): "metrics_auth token (the walk's server has the default, none; api_auth.sh checks it)",
    ("getSchedule", "503"): "before the scheduler's first model update (made at start-up, before the walk begins)",
    ("getViewer", "404"): "a server without the viewer's bundle (viewer_missing; the bundle's 404 is provoked on /assets)",
}


class Fail(Exception):
    pass


def fail(msg):
    raise Fail(msg)


def log(msg):
    print("[%s] %s" % (time.strftime("%H:%M:%S"), msg), flush=True)


# ---- the yaml ----

def to_jsonschema(o):
    """OpenAPI 3.0 Schema Objects -> JSON Schema draft 4 (recursively): nullable: true becomes
    anyOf [null, the schema]; example is dropped."""
    if isinstance(o, list):
        return [to_jsonschema(v) for v in o]
    if not isinstance(o, dict):
        return o
    out = {k: to_jsonschema(v) for k, v in o.items() if k not in ("nullable", "example")}
    if o.get("nullable") is True:
        return {"anyOf": [{"type": "null"}, out]}
    return out


class Contract:
    def __init__(self, path):
        with open(path) as f:
            self.doc = yaml.safe_load(f)
        self.js = to_jsonschema(copy.deepcopy(self.doc))
        self.resolver = jsonschema.RefResolver("", self.js)
        self.ops = {}  # (METHOD, template) -> operation
        for tmpl, item in self.doc["paths"].items():
            for m, op in item.items():
                if m in METHODS:
                    self.ops[(m.upper(), tmpl)] = op
        self.seen = set()  # (operationId, status)
        self.seen_outside = set()  # "405", "404"

    def deref(self, o):
        """Follows a $ref (local) to its object, repeatedly."""
        while isinstance(o, dict) and "$ref" in o:
            ref = o["$ref"]
            if not ref.startswith("#/"):
                fail("non-local $ref %s" % ref)
            t = self.doc
            for part in ref[2:].split("/"):
                if part not in t:
                    fail("unresolved $ref %s" % ref)
                t = t[part]
            o = t
        return o

    def validator(self, schema):
        s = to_jsonschema(schema)
        jsonschema.Draft4Validator.check_schema(s)
        return jsonschema.Draft4Validator(s, resolver=self.resolver)

    def errors(self, schema, instance):
        v = self.validator(schema)
        return ["%s at %s" % (e.message[:300], "/".join(str(p) for p in e.absolute_path))
                for e in sorted(v.iter_errors(instance), key=lambda e: list(e.absolute_path))]

    def template_of(self, path):
        """The yaml path template matching a concrete path (as the server's router: a
        parameter is one non-empty segment), or None."""
        for tmpl in self.doc["paths"]:
            rx = "^" + re.sub(r"\\\{[a-z_]+\\\}", "[^/]+", re.escape(tmpl)) + "$"
            if re.match(rx, path):
                return tmpl
        return None

    def path_methods(self, tmpl):
        return [m.upper() for m in self.doc["paths"][tmpl] if m in METHODS]

    def path_params(self, tmpl, op):
        ps = [self.deref(p) for p in self.doc["paths"][tmpl].get("parameters", []) + op.get("parameters", [])]
        return ps


def check_structure(c):
    """The yaml on its own: OpenAPI 3.0.x, $refs resolve, schemas compile, path parameters match
    their templates, operationIds unique, every response documented with a description."""
    d = c.doc
    if not str(d.get("openapi", "")).startswith("3.0."):
        fail("openapi is %r, expected 3.0.x" % d.get("openapi"))

    def walk(o, where):
        if isinstance(o, dict):
            if "$ref" in o:
                c.deref(o)
            for k, v in o.items():
                walk(v, where + "/" + str(k))
        elif isinstance(o, list):
            for i, v in enumerate(o):
                walk(v, "%s/%d" % (where, i))
    walk(d, "")
    for name, s in d["components"]["schemas"].items():
        c.validator(s)
    ids = set()
    for (m, tmpl), op in c.ops.items():
        oid = op.get("operationId")
        if not oid or oid in ids:
            fail("%s %s: missing or duplicate operationId %r" % (m, tmpl, oid))
        ids.add(oid)
        names = set(re.findall(r"\{([a-z_]+)\}", tmpl))
        declared = {p["name"] for p in c.path_params(tmpl, op) if p["in"] == "path"}
        if names != declared:
            fail("%s %s: path parameters %s declared as %s" % (m, tmpl, sorted(names), sorted(declared)))
        for p in c.path_params(tmpl, op):
            if p["in"] == "path" and p.get("required") is not True:
                fail("%s %s: path parameter %s not required" % (m, tmpl, p["name"]))
            c.validator(p["schema"])
        if not op.get("responses"):
            fail("%s %s: no responses" % (m, tmpl))
        for st, r in op["responses"].items():
            r = c.deref(r)
            if not re.match(r"^[1-5][0-9][0-9]$", str(st)) or not r.get("description"):
                fail("%s %s: response %r malformed" % (m, tmpl, st))
            for mt, content in r.get("content", {}).items():
                if "schema" not in content:
                    fail("%s %s %s %s: no schema" % (m, tmpl, st, mt))
                c.validator(content["schema"])
            for h in r.get("headers", {}).values():
                c.validator(c.deref(h)["schema"])
        if "requestBody" in op:
            for content in c.deref(op["requestBody"])["content"].values():
                c.validator(content["schema"])


def c_routes(http_c):
    src = open(http_c).read()
    m = re.search(r"static const struct route routes\[\] = \{(.*?)\n\};", src, re.S)
    if not m:
        fail("no routes[] table in %s" % http_c)
    rows = re.findall(r'\{\s*"([A-Z]+)",\s*"([^"]+)",\s*(\w+),', m.group(1))
    if not rows:
        fail("no rows in the routes[] table of %s" % http_c)
    return rows


def check_routes(c, http_c):
    table = {(m, p) for m, p, _ in c_routes(http_c)}
    yml = set(c.ops)
    if table != yml:
        fail("routes differ: only in server/http.c %s; only in openapi.yaml %s" %
             (sorted(table - yml), sorted(yml - table)))
    return sorted(table)


# ---- the server ----

class Resp:
    def __init__(self, status, headers, body):
        self.status = status
        self.headers = headers  # lower-case name -> value (the last one)
        self.body = body
        self.json = None

    def h(self, name):
        return self.headers.get(name.lower())


class Walker:
    def __init__(self, c, a):
        self.c = c
        self.a = a
        u = urllib.parse.urlsplit(a.base)
        self.host, self.port = u.hostname, u.port
        self.n = 0

    def raw(self, method, path, headers=None, body=None):
        conn = http.client.HTTPConnection(self.host, self.port, timeout=60)
        try:
            conn.putrequest(method, path, skip_accept_encoding=True)
            hs = dict(headers or {})
            if self.a.token:  # every request carries the admin token unless told (None: without)
                hs.setdefault("Authorization", "Bearer " + self.a.token)
            hs = {k: v for k, v in hs.items() if v is not None}
            if body is not None:
                hs.setdefault("Content-Length", str(len(body)))
            for k, v in hs.items():
                conn.putheader(k, v)
            conn.endheaders()
            if body is not None:
                try:
                    conn.send(body)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # refused before the body was read (413): the answer is there
            r = conn.getresponse()
            data = r.read()
            headers = {k.lower(): v for k, v in r.getheaders()}
            return Resp(r.status, headers, data)
        finally:
            conn.close()

    def call(self, what, method, path, expect, headers=None, body=None, json_body=None):
        """One request; checks it against the contract; returns the Resp. expect: a status or a
        tuple of the statuses this situation may give."""
        if json_body is not None:
            body = json.dumps(json_body).encode()
        r = self.raw(method, path, headers, body)
        self.n += 1
        exp = expect if isinstance(expect, tuple) else (expect,)
        where = "%s (%s %s)" % (what, method, path[:120])
        try:
            self.check(method, path, r, body)
        except Fail as e:
            fail("%s: %s; body: %s" % (where, e, r.body[:400]))
        if r.status not in exp:
            fail("%s: status %d, expected %s; body: %s" % (where, r.status, exp, r.body[:400]))
        code = ""
        if isinstance(r.json, dict) and isinstance(r.json.get("error"), dict):
            code = " " + r.json["error"]["code"]
        log("ok: %s -> %d%s" % (what, r.status, code))
        return r

    def check(self, method, path, r, body):
        c = self.c
        url_path = path.split("?", 1)[0]
        tmpl = c.template_of(url_path)
        m = "GET" if method == "HEAD" else method
        op = c.ops.get((m, tmpl)) if tmpl else None
        if method == "HEAD" and r.body:
            fail("a HEAD answered with a body")
        if op is None:
            # outside every operation: no token 401, no route 404, another method 405 with Allow
            if r.status == 401:
                resp, st = c.doc["components"]["responses"]["Unauthorized"], 401
            elif tmpl is None:
                resp, st = c.doc["components"]["responses"]["NoSuchRoute"], 404
            else:
                resp, st = c.doc["components"]["responses"]["MethodNotAllowed"], 405
                allowed = []
                for x in c.path_methods(tmpl):
                    allowed += ["GET", "HEAD"] if x == "GET" else [x]
                got = [x.strip() for x in (r.h("Allow") or "").split(",")]
                if sorted(got) != sorted(allowed):
                    fail("Allow %r, the yaml's methods of %s are %s" % (r.h("Allow"), tmpl, allowed))
            if r.status != st:
                fail("status %d where the contract says %d" % (r.status, st))
            self.c.seen_outside.add(str(st))
        else:
            st = str(r.status)
            if st not in op["responses"]:
                fail("status %s is not one %s %s documents (%s)" % (st, m, tmpl, sorted(op["responses"])))
            resp = c.deref(op["responses"][st])
            c.seen.add((op["operationId"], st))
            if method == "POST" and "requestBody" in op and body is not None:
                self.check_request(op, r, body)
        # headers
        for name, h in resp.get("headers", {}).items():
            h = c.deref(h)
            v = r.h(name)
            if v is None:
                if h.get("required"):
                    fail("documented header %s missing" % name)
                continue
            sch = h["schema"]
            inst = v
            if sch.get("type") == "integer":
                if not re.match(r"^[0-9]+$", v):
                    fail("header %s: %r is not an integer" % (name, v))
                inst = int(v)
            errs = c.errors(sch, inst)
            if errs:
                fail("header %s: %r: %s" % (name, v, errs[0]))
        # our own headers: only where documented
        documented = {n.lower() for n in resp.get("headers", {})}
        for k in r.headers:
            if k.startswith("x-tetrapacs-") and k not in documented:
                fail("header %s is not documented for a %d" % (k, r.status))
        # body
        content = resp.get("content", {})
        ctype = (r.h("Content-Type") or "").split(";")[0].strip()
        if not content:
            if r.body:
                fail("a %d has a body" % r.status)
            return
        if ctype not in content:
            fail("Content-Type %r, documented: %s" % (ctype, sorted(content)))
        if method == "HEAD":
            return
        if ctype == "application/json":
            try:
                r.json = json.loads(r.body)
            except ValueError as e:
                fail("body is not JSON: %s" % e)
            errs = c.errors(content[ctype]["schema"], r.json)
            if errs:
                fail("body does not validate against the %d schema: %s" % (r.status, "; ".join(errs[:3])))
        else:
            if str(len(r.body)) != r.h("Content-Length"):
                fail("body of %d bytes, Content-Length %s" % (len(r.body), r.h("Content-Length")))

    def check_request(self, op, r, body):
        """The request schema agrees with the server on this body."""
        try:
            inst = json.loads(body)
        except ValueError:
            return  # not JSON: the server's invalid_json, no schema question
        sch = self.c.deref(op["requestBody"])["content"]["application/json"]["schema"]
        errs = self.c.errors(sch, inst)
        code = r.json["error"]["code"] if r.status >= 400 and isinstance(r.json, dict) else None
        if r.status == 202 and errs:
            fail("the server accepted a body the request schema refuses: %s" % errs[0])
        if code in ("invalid_body", "invalid_params", "unknown_profile") and not errs:
            fail("the server refused (%s) a body the request schema accepts" % code)

    # ---- helpers of the walk ----

    def job(self, jid, expect=200):
        return self.call("job %s" % jid, "GET", "/api/v1/jobs/%s" % jid, expect)

    def wait_job(self, jid, states, seconds, every=0.5):
        t = time.time() + seconds
        while True:
            r = self.job(jid)
            if r.json["state"] in states:
                return r.json
            if time.time() > t:
                fail("job %s is %s after %d s, expected %s" % (jid, r.json["state"], seconds, states))
            time.sleep(every)

    def accepted(self, r, joined=None):
        j = r.json
        if r.h("Location") != "/api/v1/jobs/%d" % j["id"] or j["links"]["self"] != r.h("Location"):
            fail("202: Location %s for job %d" % (r.h("Location"), j["id"]))
        if joined is not None and j["joined"] != joined:
            fail("202: joined %s, expected %s" % (j["joined"], joined))
        return j["id"]

    def results(self, uid):
        return self.call("results of %s" % uid[-12:], "GET", "/api/v1/series/%s/results" % uid, 200).json

    def sql(self, q, args=()):
        db = sqlite3.connect("%s/index.sqlite" % self.a.data, timeout=10)
        try:
            cur = db.execute(q, args)
            rows = cur.fetchall()
            db.commit()
            return rows
        finally:
            db.close()

    def head_like_get(self, what, path, headers=None):
        """HEAD answers as the GET: same status, the same headers but Date, no body."""
        g = self.call(what + " (GET)", "GET", path, (200, 202, 206, 304, 416), headers)
        h = self.call(what + " (HEAD)", "HEAD", path, g.status, headers)
        for k in set(g.headers) | set(h.headers):
            if k in ("date", "content-length"):
                continue
            if g.h(k) != h.h(k):
                fail("%s: HEAD header %s %r, GET %r" % (what, k, h.h(k), g.h(k)))
        return g


def walk_viewer(w):
    """The web viewer's files (docs/viewer.md): the page, its script, 304s, an absent asset."""
    r = w.call("the viewer's page", "GET", "/", 200)
    m = re.search(rb'src="(/assets/[^"]+\.js)"', r.body)
    if not m or r.h("Cache-Control") != "no-cache":
        fail("the viewer's page: no script, or Cache-Control %s" % r.h("Cache-Control"))
    w.call("the viewer's page If-None-Match", "GET", "/", 304, {"If-None-Match": r.h("ETag")})
    w.head_like_get("the viewer's page", "/")
    js = m.group(1).decode()
    r = w.call("the viewer's script", "GET", js, 200)
    if r.h("Cache-Control") != "public, max-age=31536000, immutable":
        fail("a hashed asset's Cache-Control: %s" % r.h("Cache-Control"))
    w.call("the viewer's script If-None-Match", "GET", js, 304, {"If-None-Match": r.h("ETag")})
    for name in ("none.js", ".hidden", "%2e%2e"):
        w.call("no asset %s" % name, "GET", "/assets/" + name, 404)


def walk_query(w, ct, tiny):
    """The query routes (issue 15: studies, series, instances, files, reports) in each
    situation their yaml documents. The CT is stable with its ct-organ result done (so a report
    exists); the tiny series' stored file is truncated (its row's size is not the file's)."""
    (st_ct,) = w.sql("SELECT t.study_uid FROM studies t JOIN series s ON s.study_pk = t.pk WHERE s.series_uid = ?",
                     (ct,))[0]
    sop, path, size = w.sql("SELECT i.sop_uid, i.path, i.size FROM instances i JOIN series s ON s.pk = i.series_pk "
                            "WHERE s.series_uid = ? ORDER BY i.instance_number LIMIT 1", (ct,))[0]
    (sop_tiny,) = w.sql("SELECT i.sop_uid FROM instances i JOIN series s ON s.pk = i.series_pk "
                        "WHERE s.series_uid = ?", (tiny,))[0]
    r = w.call("study list", "GET", "/api/v1/studies", 200)
    if st_ct not in [s["StudyInstanceUID"] for s in r.json["studies"]] or r.json["total"] < 1:
        fail("the study list lacks the CT's study: %s" % r.json)
    w.head_like_get("study list", "/api/v1/studies?limit=1")
    r = w.call("study list by PatientID and date range", "GET",
               "/api/v1/studies?PatientID=TS-CT-*&StudyDate=20221201-20221231&Modality=CT&limit=5&offset=0", 200)
    if [s["StudyInstanceUID"] for s in r.json["studies"]] != [st_ct]:
        fail("the filtered study list: %s" % r.json)
    for q in ("StudyDate=2022-12-08", "limit=0", "offset=x", "Nope=1"):
        w.call("study list ?%s" % q, "GET", "/api/v1/studies?" + q, 400)
    r = w.call("the CT's study", "GET", "/api/v1/studies/" + st_ct, 200)
    if r.json["NumberOfStudyRelatedInstances"] < 20:
        fail("the CT's study: %s" % r.json)
    w.head_like_get("study", "/api/v1/studies/" + st_ct)
    r = w.call("the CT study's series", "GET", "/api/v1/studies/%s/series" % st_ct, 200)
    if ct not in [s["SeriesInstanceUID"] for s in r.json["series"]]:
        fail("the study's series: %s" % r.json)
    for p, code in (("/api/v1/studies/1.2.x", 400), ("/api/v1/studies/1.2.3.4.5", 404),
                    ("/api/v1/studies/1.2.x/series", 400), ("/api/v1/studies/1.2.3.4.5/series", 404),
                    ("/api/v1/series/1.2.x", 400), ("/api/v1/series/1.2.3.4.5", 404),
                    ("/api/v1/series/1.2.x/instances", 400), ("/api/v1/series/1.2.3.4.5/instances", 404),
                    ("/api/v1/instances/1.2.x/file", 400), ("/api/v1/instances/1.2.3.4.5/file", 404),
                    ("/api/v1/series/1.2.x/report?profile=ct-organ", 400),
                    ("/api/v1/series/1.2.3.4.5/report?profile=ct-organ", 404)):
        w.call("%s" % p[8:], "GET", p, code)
    r = w.call("the CT series", "GET", "/api/v1/series/" + ct, 200)
    g = r.json["geometry"]
    if not g or g["dims"][:2] != [512, 512] or r.json["results"]["ct-organ"]["state"] not in ("ready", "stale"):
        fail("the CT series: %s" % r.json)
    w.head_like_get("series", "/api/v1/series/" + ct)
    w.call("the tiny series", "GET", "/api/v1/series/" + tiny, 200)
    r = w.call("instances of the CT", "GET", "/api/v1/series/%s/instances?limit=5&offset=1" % ct, 200)
    if len(r.json["instances"]) != 5 or not r.json["more"]:
        fail("a page of instances: %s" % r.json)
    w.call("instances ?limit=0", "GET", "/api/v1/series/%s/instances?limit=0" % ct, 400)
    r = w.head_like_get("an instance", "/api/v1/instances/" + sop)
    if r.json["SeriesInstanceUID"] != ct or r.json["size"] != size or r.json["Rows"] != 512:
        fail("the instance: %s" % r.json)
    w.call("an instance ?x=1", "GET", "/api/v1/instances/%s?x=1" % sop, 400)
    w.call("a malformed instance UID", "GET", "/api/v1/instances/1.2.x", 400)
    w.call("an unknown instance", "GET", "/api/v1/instances/1.2.3.4.5", 404)
    F = "/api/v1/instances/%s/file" % sop
    r = w.head_like_get("instance file", F)
    with open("%s/%s" % (w.a.data, path), "rb") as fh:
        if r.body != fh.read():
            fail("the instance file is not DATA/%s" % path)
    etag = r.h("ETag")
    w.call("instance file bytes=128-131", "GET", F, 206, {"Range": "bytes=128-131"})
    w.call("instance file If-None-Match", "GET", F, 304, {"If-None-Match": etag})
    w.call("instance file bytes=size-", "GET", F, 416, {"Range": "bytes=%d-" % size})
    w.call("the tiny series' truncated file: 503 file_replaced", "GET", "/api/v1/instances/%s/file" % sop_tiny, 503)
    try:
        w.sql("UPDATE instances SET path = 'dicom/../index.sqlite' WHERE sop_uid = ?", (sop,))
        r = w.call("instance file whose row names dicom/../index.sqlite", "GET", F, 500)
        if r.json["error"]["code"] != "unsafe_path":
            fail("500: %s" % r.json)
    finally:
        w.sql("UPDATE instances SET path = ? WHERE sop_uid = ?", (path, sop))
    R = "/api/v1/series/%s/report?profile=ct-organ" % ct
    r = w.head_like_get("report", R)
    if r.json.get("profile") != "ct-organ" or r.json.get("series_uid") != ct:
        fail("report: %s" % r.body[:300])
    w.call("report If-None-Match", "GET", R, 304, {"If-None-Match": r.h("ETag")})
    w.call("report of a profile without a result", "GET", "/api/v1/series/%s/report?profile=mr-brain" % ct, 404)
    w.call("report without a profile", "GET", "/api/v1/series/%s/report" % ct, 400)
    w.call("report of an unknown profile", "GET", "/api/v1/series/%s/report?profile=x" % ct, 400)
    return st_ct, sop


def walk(w):
    a = w.a
    ct, tiny = a.ct, a.tiny
    S, T = "/api/v1/series/" + ct, "/api/v1/series/" + tiny
    seed = [float(x) for x in a.seed.split(",")]
    organ = {"profile": "ct-organ", "params": {"seed_mm": seed, "mesh": {"edge_mm": 0}}}

    # -- health --
    h = w.call("health", "GET", "/api/v1/health", 200).json
    if h["status"] != "ok" or h["series"] < 2:
        fail("health: %s" % h)
    w.head_like_get("health", "/api/v1/health")

    # -- metrics (the exposition format itself: tests/integration/api_metrics.sh) --
    m = w.call("metrics", "GET", "/api/v1/metrics", 200)
    if b"# TYPE tetrapacs_instances_stored_total counter\n" not in m.body:
        fail("metrics: no tetrapacs_instances_stored_total family")
    w.head_like_get("metrics", "/api/v1/metrics")

    # -- the scheduler's view (its figures: tests/unit/server_peak.c, server_sched.c, sched_sim.sh) --
    for _ in range(100):  # published by the first model update, queued at start-up
        if w.raw("GET", "/api/v1/schedule").status != 503:
            break
        time.sleep(0.1)
    sch = w.call("schedule", "GET", "/api/v1/schedule", 200).json
    if not isinstance(sch, dict) or not sch.get("policy"):
        fail("schedule: no policy in %s" % str(sch)[:200])
    w.head_like_get("schedule", "/api/v1/schedule")

    # -- the tiny series: its job fails at once (its file is truncated) --
    r = w.call("GET mask of the tiny series creates its job", "GET", T + "/mask?profile=ct-bone", 202)
    job_a = w.accepted(r, joined=False)
    if r.json["state"] != "queued" or r.json["class"] != "on-demand" or r.json["params"] != {}:
        fail("a new job: %s" % r.json)

    # -- the CT: the spleen job (POST), joined by the same POST --
    r = w.call("POST the spleen job", "POST", S + "/jobs", 202, {"Content-Type": "application/json"}, json_body=organ)
    job_b = w.accepted(r, joined=False)
    if "retry-after" in r.headers:
        fail("POST's 202 has a Retry-After")
    if r.json["params"] != organ["params"] or r.json["profile"] != "ct-organ" or r.json["series_uid"] != ct:
        fail("the job does not hold what was posted: %s" % r.json)
    r = w.call("POST the same job again joins it", "POST", S + "/jobs", 202, json_body=organ)
    if w.accepted(r, joined=True) != job_b:
        fail("the second POST did not join job %d" % job_b)
    # keys in another order and a null params: the same canonical key / the defaults
    swapped = {"params": {"mesh": {"edge_mm": 0}, "seed_mm": seed}, "profile": "ct-organ"}
    if w.accepted(w.call("POST with the keys in another order joins it", "POST", S + "/jobs", 202,
                         json_body=swapped), joined=True) != job_b:
        fail("reordered params did not join job %d" % job_b)

    # -- a GET of the CT's ct-bone mesh queues a job, a HEAD of its mask joins it, DELETE cancels it --
    r = w.call("GET mesh ct-bone of the CT (no result) creates a job", "GET", S + "/mesh?profile=ct-bone", 202)
    job_c = w.accepted(r, joined=False)
    r = w.call("HEAD mask ct-bone joins it", "HEAD", S + "/mask?profile=ct-bone", 202)
    if r.h("Location") != "/api/v1/jobs/%d" % job_c:
        fail("HEAD of the mask: Location %s, not job %d's" % (r.h("Location"), job_c))
    r = w.call("GET mask ct-bone joins it", "GET", S + "/mask?profile=ct-bone", 202)
    w.accepted(r, joined=True)
    w.accepted(w.call("GET volume ct-bone joins it", "GET", S + "/volume?profile=ct-bone", 202), joined=True)
    r = w.call("DELETE the queued job", "DELETE", "/api/v1/jobs/%d" % job_c, 200)
    if r.json["state"] != "cancelled" and not r.json["cancel_requested"]:
        fail("DELETE of a queued job: %s" % r.json)
    w.wait_job(job_c, ("cancelled",), 20, 0.2)
    w.head_like_get("job", "/api/v1/jobs/%d" % job_c)

    # -- the failed job: 422 on both files, DELETE leaves it as it is --
    ja = w.wait_job(job_a, ("failed",), 60, 0.2)
    if ja["exit_status"] is None or not ja["reason"]:
        fail("a failed job without exit_status or reason: %s" % ja)
    for kind in ("mask", "mesh", "volume"):
        r = w.call("GET %s of the failed job's result" % kind, "GET", T + "/%s?profile=ct-bone" % kind, 422)
        if r.h("Location") != "/api/v1/jobs/%d" % job_a or r.json["job"]["id"] != job_a:
            fail("422: Location %s, job %s" % (r.h("Location"), r.json["job"]["id"]))
    r = w.call("DELETE a failed job", "DELETE", "/api/v1/jobs/%d" % job_a, 200)
    if r.json["state"] != "failed":
        fail("DELETE changed a failed job: %s" % r.json)
    t = w.results(tiny)
    if [(p["profile"], p["state"]) for p in t["profiles"]] != [("ct-bone", "failed")]:
        fail("results of the tiny series: %s" % t)

    # -- 400 and 404 of the result routes --
    for kind in ("mask", "mesh", "volume"):
        for bad in ("1.2.x", "1..2", ".1", "1" * 65):
            w.call("%s: malformed UID %s" % (kind, bad[:10]), "GET", "/api/v1/series/%s/%s?profile=ct-bone" % (bad, kind), 400)
        w.call("%s: no profile" % kind, "GET", S + "/" + kind, 400)
        w.call("%s: empty profile" % kind, "GET", S + "/%s?profile=" % kind, 400)
        w.call("%s: unknown profile" % kind, "GET", S + "/%s?profile=ct-heart" % kind, 400)
        r = w.call("%s: ct-organ without a result needs params" % kind, "GET", T + "/%s?profile=ct-organ" % kind, 400)
        if r.json["error"]["code"] != "params_required":
            fail("ct-organ GET: %s" % r.json)
        w.call("%s: unknown series" % kind, "GET", "/api/v1/series/1.2.3.4.5/%s?profile=ct-bone" % kind, 404)
    w.call("results: malformed UID", "GET", "/api/v1/series/1.2.x/results", 400)
    w.call("results: unknown series", "GET", "/api/v1/series/1.2.3.4.5/results", 404)

    # -- POST: every refusal, the request schema agreeing --
    P = S + "/jobs"
    w.call("POST: malformed UID", "POST", "/api/v1/series/1.2.x/jobs", 400, json_body={"profile": "ct-bone"})
    w.call("POST: unknown series", "POST", "/api/v1/series/1.2.3.4.5/jobs", 404, json_body={"profile": "ct-bone"})
    for what, body in [("invalid JSON", b'{"profile": "ct-bone",, }'), ("truncated JSON", b'{"profile": "ct-b'),
                       ("empty body", b"")]:
        r = w.call("POST: " + what, "POST", P, 400, body=body)
        if r.json["error"]["code"] != ("invalid_body" if what == "empty body" else "invalid_json"):
            fail("POST %s: %s" % (what, r.json))
    for what, body, code in [
            ("a body that is not an object", [1, 2], "invalid_body"),
            ("no profile", {}, "invalid_body"),
            ("a profile that is not a string", {"profile": 7}, "invalid_body"),
            ("an unknown top-level field", {"profile": "ct-bone", "priority": 9}, "invalid_body"),
            ("an unknown profile", {"profile": "ct-heart"}, "unknown_profile"),
            ("params not an object", {"profile": "ct-bone", "params": [1]}, "invalid_params"),
            ("ct-organ without params", {"profile": "ct-organ"}, "invalid_params"),
            ("ct-organ with null params", {"profile": "ct-organ", "params": None}, "invalid_params"),
            ("ct-organ without its seed", {"profile": "ct-organ", "params": {}}, "invalid_params"),
            ("a seed of two numbers", {"profile": "ct-organ", "params": {"seed_mm": [1, 2]}}, "invalid_params"),
            ("a seed out of range", {"profile": "ct-organ", "params": {"seed_mm": [1, 2, 2e6]}}, "invalid_params"),
            ("an unknown parameter", {"profile": "ct-bone", "params": {"colour": 1}}, "invalid_params"),
            ("an unknown method", {"profile": "ct-bone", "params": {"method": "magic"}}, "invalid_params"),
            ("method region without a seed", {"profile": "ct-bone", "params": {"method": "region"}}, "invalid_params"),
            ("lbf.sigma out of range", {"profile": "ct-bone", "params": {"lbf": {"sigma": 0}}}, "invalid_params"),
            ("an unknown lbf key", {"profile": "ct-bone", "params": {"lbf": {"speed": 1}}}, "invalid_params"),
            ("lbf.coarse not a boolean", {"profile": "ct-bone", "params": {"lbf": {"coarse": 1}}}, "invalid_params"),
            ("mesh.label not an integer", {"profile": "ct-bone", "params": {"mesh": {"label": 1.5}}}, "invalid_params"),
            ("mesh.min_dihedral out of range", {"profile": "ct-bone", "params": {"mesh": {"min_dihedral": 31}}},
             "invalid_params")]:
        r = w.call("POST: " + what, "POST", P, 400, json_body=body)
        if r.json["error"]["code"] != code:
            fail("POST %s: code %s, expected %s" % (what, r.json["error"]["code"], code))
    # announced by Content-Length: refused before the body is sent
    w.call("POST: a body over 1 MiB (Content-Length)", "POST", P, 413, {"Content-Length": str(1024 * 1024 + 1)})
    # a valid body for another profile on the failing series: accepted as the schema says (its
    # job fails at once, like the tiny series' others)
    r = w.call("POST a generic job with params on the tiny series", "POST", T + "/jobs", 202,
               json_body={"profile": "generic", "params": {"method": "otsu", "mesh": {"label": 0, "edge_mm": 3},
                                                           "lbf": {"coarse": False}}})
    job_d = w.accepted(r, joined=False)

    # -- the job list and one job --
    for q in ("", "?state=queued", "?state=failed&series=%s" % tiny, "?limit=1", "?limit=1000", "?state=&series=&limit=",
              "?series=%s" % ct):
        r = w.call("job list %s" % q, "GET", "/api/v1/jobs" + q, 200)
        ids = [j["id"] for j in r.json["jobs"]]
        if ids != sorted(ids, reverse=True):
            fail("job list %s not newest first: %s" % (q, ids))
        if q == "?limit=1" and len(ids) != 1:
            fail("limit=1 gave %d jobs" % len(ids))
        if q.startswith("?state=failed") and (job_a not in ids or any(j["state"] != "failed" for j in r.json["jobs"])):
            fail("state=failed: %s" % ids)
        if q == "?series=%s" % ct and sorted(ids) != sorted([job_b, job_c]):
            fail("series=CT: %s, expected %s" % (ids, [job_b, job_c]))
    w.head_like_get("job list", "/api/v1/jobs?limit=2")
    for q in ("?state=sleeping", "?limit=0", "?limit=1001", "?limit=ten", "?limit=-1", "?series=../x", "?series=1..2"):
        w.call("job list %s" % q, "GET", "/api/v1/jobs" + q, 400)
    for bad in ("abc", "0", "-1", "1.5", "123456789012345678901234567890"):
        w.call("job id %s" % bad[:12], "GET", "/api/v1/jobs/" + bad, 400)
        w.call("DELETE job id %s" % bad[:12], "DELETE", "/api/v1/jobs/" + bad, 400)
    w.call("an unknown job", "GET", "/api/v1/jobs/999999", 404)
    w.call("DELETE an unknown job", "DELETE", "/api/v1/jobs/999999", 404)

    # -- outside the operations: other methods (405 with Allow), no route (404) --
    concrete = {"/api/v1/health": "/api/v1/health", "/api/v1/metrics": "/api/v1/metrics",
                "/api/v1/schedule": "/api/v1/schedule", "/api/v1/series/{uid}/jobs": P,
                "/api/v1/series/{uid}/results": S + "/results", "/api/v1/series/{uid}/mask": S + "/mask?profile=ct-bone",
                "/api/v1/series/{uid}/mesh": S + "/mesh?profile=ct-bone", "/api/v1/jobs": "/api/v1/jobs",
                "/api/v1/jobs/{id}": "/api/v1/jobs/%d" % job_a}
    (st_ct,) = w.sql("SELECT t.study_uid FROM studies t JOIN series s ON s.study_pk = t.pk WHERE s.series_uid = ?",
                     (ct,))[0]
    (sop_ct,) = w.sql("SELECT i.sop_uid FROM instances i JOIN series s ON s.pk = i.series_pk WHERE s.series_uid = ? "
                      "LIMIT 1", (ct,))[0]
    concrete.update({"/api/v1/studies": "/api/v1/studies", "/api/v1/studies/{uid}": "/api/v1/studies/" + st_ct,
                     "/api/v1/studies/{uid}/series": "/api/v1/studies/%s/series" % st_ct, "/api/v1/series/{uid}": S,
                     "/api/v1/series/{uid}/instances": S + "/instances",
                     "/api/v1/instances/{uid}/file": "/api/v1/instances/%s/file" % sop_ct,
                     "/api/v1/instances/{uid}": "/api/v1/instances/" + sop_ct,
                     "/api/v1/series/{uid}/report": S + "/report?profile=ct-organ"})
    # the volume beside the mask, and the web viewer's files (docs/viewer.md)
    concrete.update({"/api/v1/series/{uid}/volume": S + "/volume?profile=ct-bone", "/": "/",
                     "/assets/{name}": "/assets/none.js"})
    if set(concrete) != set(w.c.doc["paths"]):
        fail("the walk knows the paths %s, the yaml has %s" % (sorted(concrete), sorted(w.c.doc["paths"])))
    for tmpl, path in concrete.items():
        have = w.c.path_methods(tmpl)
        for m in ("GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS"):
            if m not in have and not (m == "HEAD" and "GET" in have):
                w.call("%s on %s" % (m, tmpl), m, path, 405, body=b"{}" if m in ("POST", "PUT", "PATCH") else None)
    for path in ("/nothing", "/assets", "/api/v1", "/api/v1/nothing", S + "/dicom", S + "/results/", "/api/v1/jobs/", "/api/v2/health"):
        w.call("no route %s" % path[-30:], "GET", path, 404)

    # -- the spleen job: running, then done --
    seen_running = False
    t_end = time.time() + 150
    while True:
        res = w.results(ct)
        organ_state = {p["profile"]: p for p in res["profiles"]}.get("ct-organ")
        if organ_state is None:
            fail("results of the CT lack ct-organ: %s" % res)
        if organ_state["state"] == "running":
            seen_running = True
        if organ_state["state"] == "done":
            break
        if organ_state["state"] not in ("queued", "running") or time.time() > t_end:
            fail("the spleen job: %s" % organ_state)
        time.sleep(1)
    log("ok: the spleen job is done (its running state %s)" % ("seen and valid" if seen_running else "not caught"))
    states = sorted((p["profile"], p["state"]) for p in res["profiles"])
    if states != [("ct-bone", "none"), ("ct-organ", "done")]:
        fail("results of the CT: %s" % states)
    files = {f["kind"]: f for f in organ_state["result"]["files"]}
    degraded = organ_state["result"]["degraded"]
    if organ_state["job"]["progress"]["fraction"] != 1 or organ_state["result"]["job_id"] != job_b:
        fail("a done job: %s" % organ_state)
    w.wait_job(job_d, ("failed",), 60, 0.2)

    # -- the files: 200, HEAD, 206, 304, 416 --
    for kind in ("mask", "mesh", "volume"):
        U = S + "/%s?profile=ct-organ" % kind
        r = w.head_like_get("%s 200" % kind, U)
        f = files[kind]
        if r.status != 200 or r.h("Content-Type") != FILE_TYPES[kind]:
            fail("%s: %d %s" % (kind, r.status, r.h("Content-Type")))
        if r.h("ETag") != '"%s"' % f["hash"] or len(r.body) != f["size"]:
            fail("%s: ETag %s size %d, the results list says %s %d" % (kind, r.h("ETag"), len(r.body), f["hash"], f["size"]))
        if f["url"] != U:
            fail("%s: url %s" % (kind, f["url"]))
        if "x-tetrapacs-stale" in r.headers:
            fail("a fresh result flagged stale")
        if ("x-tetrapacs-degraded" in r.headers) != degraded:
            fail("X-Tetrapacs-Degraded %s where the result's degraded is %s" % (r.h("X-Tetrapacs-Degraded"), degraded))
        size, etag, lm = f["size"], r.h("ETag"), r.h("Last-Modified")
        r = w.call("%s bytes=0-99" % kind, "GET", U, 206, {"Range": "bytes=0-99"})
        if r.h("Content-Range") != "bytes 0-99/%d" % size or len(r.body) != 100:
            fail("%s range: %s, %d bytes" % (kind, r.h("Content-Range"), len(r.body)))
        w.call("%s bytes=-10" % kind, "GET", U, 206, {"Range": "bytes=-10"})
        w.head_like_get("%s 206" % kind, U, {"Range": "bytes=10-"})
        w.call("%s If-Range with the ETag" % kind, "GET", U, 206, {"Range": "bytes=0-9", "If-Range": etag})
        w.call("%s If-Range with another tag" % kind, "GET", U, 200, {"Range": "bytes=0-9", "If-Range": '"older"'})
        w.call("%s several ranges: the whole" % kind, "GET", U, 200, {"Range": "bytes=0-9,20-29"})
        w.call("%s a malformed range: the whole" % kind, "GET", U, 200, {"Range": "bytes=abc"})
        for inm in (etag, "W/" + etag, '"other", ' + etag, "*"):
            r = w.call("%s If-None-Match: %s" % (kind, inm[:14]), "GET", U, 304, {"If-None-Match": inm})
            if r.h("ETag") != etag or r.h("Content-Length") != str(size):
                fail("304: ETag %s Content-Length %s" % (r.h("ETag"), r.h("Content-Length")))
        w.call("%s If-None-Match another tag" % kind, "GET", U, 200, {"If-None-Match": '"other"'})
        w.call("%s If-Modified-Since Last-Modified" % kind, "GET", U, 304, {"If-Modified-Since": lm})
        w.call("%s If-Modified-Since 1970" % kind, "GET", U, 200, {"If-Modified-Since": "Thu, 01 Jan 1970 00:00:00 GMT"})
        w.head_like_get("%s 304" % kind, U, {"If-None-Match": etag})
        for rg in ("bytes=%d-" % size, "bytes=-0"):
            r = w.call("%s %s" % (kind, rg), "GET", U, 416, {"Range": rg})
            if r.h("Content-Range") != "bytes */%d" % size:
                fail("416: Content-Range %s" % r.h("Content-Range"))

    # -- a file being replaced (not its row's size): 503 result_replaced, Retry-After 1 --
    for kind in ("mask", "mesh", "volume"):
        (path,) = w.sql("SELECT path FROM result_files WHERE series_uid = ? AND profile = 'ct-organ' AND kind = ?",
                        (ct, kind))[0]
        full = "%s/%s" % (a.data, path)
        os.chmod(full, os.stat(full).st_mode | 0o200)
        with open(full, "ab") as fh:
            fh.write(b"x")
        try:
            r = w.call("%s of another size than its row" % kind, "GET", S + "/%s?profile=ct-organ" % kind, 503)
        finally:
            with open(full, "r+b") as fh:
                fh.truncate(files[kind]["size"])
        if r.json["error"]["code"] != "result_replaced" or r.h("Retry-After") != "1":
            fail("503: %s, Retry-After %s" % (r.json, r.h("Retry-After")))
    # -- a row naming a path outside results/: 500 unsafe_path --
    rows = w.sql("SELECT kind, path FROM result_files WHERE series_uid = ? AND profile = 'ct-organ'", (ct,))
    try:
        w.sql("UPDATE result_files SET path = 'results/../index.sqlite' WHERE series_uid = ? AND profile = 'ct-organ'",
              (ct,))
        for kind in ("mask", "mesh", "volume"):
            r = w.call("%s whose row names results/../index.sqlite" % kind, "GET", S + "/%s?profile=ct-organ" % kind, 500)
            if r.json["error"]["code"] != "unsafe_path":
                fail("500: %s" % r.json)
    finally:
        for kind, path in rows:
            w.sql("UPDATE result_files SET path = ? WHERE series_uid = ? AND profile = 'ct-organ' AND kind = ?",
                  (path, ct, kind))
    w.call("the mask again once the row is restored", "GET", S + "/mask?profile=ct-organ", 200)
    walk_viewer(w)
    walk_query(w, ct, tiny)

    # -- a late instance: 409 while the series receives, then the result stale --
    got409 = None
    for attempt in range(4):
        lf = a.late if attempt == 0 else "%s.%d" % (a.late, attempt)
        if attempt:  # the series turned stable before the POST: one more late instance
            subprocess.run(["cp", a.late, lf], check=True)
            subprocess.run(["dcmodify", "-q", "-nb", "-gin", lf], check=True)
        subprocess.run(["storescu", "-xv", "-aec", "TETRAPACS", "127.0.0.1", str(a.dicom_port), lf],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        r = w.call("POST right after a late instance", "POST", P, (409, 202), json_body=organ)
        if r.status == 409:
            got409 = r
            break
    if not got409:
        fail("no 409 in 4 tries: the series turned stable before each POST")
    t_end = time.time() + 20
    while True:
        res = w.results(ct)
        st = {p["profile"]: p for p in res["profiles"]}["ct-organ"]
        if st["state"] == "stale":
            break
        if time.time() > t_end:
            fail("the result did not turn stale: %s" % st)
        time.sleep(0.5)
    for kind in ("mask", "mesh", "volume"):
        r = w.call("stale %s" % kind, "GET", S + "/%s?profile=ct-organ" % kind, 200)
        if r.h("X-Tetrapacs-Stale") != "1":
            fail("a stale %s without X-Tetrapacs-Stale: 1" % kind)
        w.call("stale %s 304" % kind, "GET", S + "/%s?profile=ct-organ" % kind, 304,
               {"If-None-Match": r.h("ETag")})
        r = w.call("stale %s 416" % kind, "GET", S + "/%s?profile=ct-organ" % kind, 416, {"Range": "bytes=-0"})
        if r.h("X-Tetrapacs-Stale") != "1":
            fail("a stale %s's 416 without X-Tetrapacs-Stale: 1" % kind)
    w.results(ct)
    w.call("health at the end", "GET", "/api/v1/health", 200)

    # -- access control (--token given: the server runs with http_auth token): every operation
    # whose security needs a token answers 401 without one and with an unknown one, and 403 to
    # the read token where it documents a 403; outside the operations, 401 before 404 and 405 --
    if a.token:
        for (m, tmpl), op in sorted(w.c.ops.items()):
            sec = op.get("security", w.c.doc.get("security", []))
            if not sec or {} in sec:
                continue
            if "401" not in op["responses"]:
                fail("%s %s needs a token (security) but documents no 401" % (m, tmpl))
            path = re.sub(r"\{[a-z_]+\}", "1", tmpl.replace("{uid}", ct))
            w.call("%s %s without a token" % (m, tmpl), m, path, 401, {"Authorization": None})
            w.call("%s %s with an unknown token" % (m, tmpl), m, path, 401, {"Authorization": "Bearer tp_unknown"})
            if "403" in op["responses"]:
                w.call("%s %s with a read token" % (m, tmpl), m, path, 403, {"Authorization": "Bearer " + a.read_token})
        w.call("a path that is no route, without a token", "GET", "/api/v1/no-such-route", 401, {"Authorization": None})
        w.call("another method on a known path, without a token", "PUT", "/api/v1/jobs", 401, {"Authorization": None})

    # -- coverage: every documented (operation, status) seen --
    missing = []
    for (m, tmpl), op in sorted(w.c.ops.items()):
        for st in op["responses"]:
            key = (op["operationId"], st)
            if key in w.c.seen:
                continue
            if key in UNPROVOKED or ("*", st) in UNPROVOKED:
                continue
            missing.append("%s %s %s" % (m, tmpl, st))
    for st in ("404", "405") + (("401",) if a.token else ()):
        if st not in w.c.seen_outside:
            missing.append("outside the operations: %s" % st)
    if missing:
        fail("documented but never answered in the walk: %s" % missing)
    unseen = sorted("%s %s (%s)" % (k[0], k[1], UNPROVOKED.get(k) or UNPROVOKED[("*", k[1])])
                    for (m, tmpl), op in w.c.ops.items() for k in [(op["operationId"], s) for s in op["responses"]]
                    if k not in w.c.seen)
    log("ok: %d requests; every documented status answered but: %s" % (w.n, "; ".join(unseen)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("cmd", choices=["routes", "walk"])
    ap.add_argument("openapi")
    ap.add_argument("http_c")
    ap.add_argument("--base")
    ap.add_argument("--data")
    ap.add_argument("--dicom-port", type=int)
    ap.add_argument("--ct")
    ap.add_argument("--tiny")
    ap.add_argument("--seed")
    ap.add_argument("--late")
    ap.add_argument("--token", help="an admin token, sent with every request (the server has http_auth token)")
    ap.add_argument("--read-token", help="a read token (the 403s)")
    a = ap.parse_args()
    try:
        c = Contract(a.openapi)
        check_structure(c)
        routes = check_routes(c, a.http_c)
        if a.cmd == "routes":
            log("ok: openapi.yaml is well formed and has the %d routes of server/http.c: %s" %
                (len(routes), ", ".join("%s %s" % r for r in routes)))
            return 0
        walk(Walker(c, a))
    except Fail as e:
        print("FAIL: %s" % e, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
