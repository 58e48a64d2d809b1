"""Helper of tests/bench/service.sh (make bench-service): a planning workstation's side of one
result, from right after the push until the mesh is served, on one kept-alive HTTP connection.

  service_client.py get  BASE UID PROFILE [--timeout S] [--poll S]
      GET .../mesh?profile=P until it is not 409: 202 creates the on-demand job (or 200: done).
  service_client.py post BASE UID PROFILE PARAMS_JSON [--timeout S] [--poll S]
      POST .../jobs {"profile", "params"} until 202 (409 while receiving).
In both, the job the 202's Location names is then polled (GET /api/v1/jobs/{id}, a read) until
done, and .../mesh?profile=P fetched (200): the 202 says where the job stands, and asking the
mesh URL again would be a job request each time.

Prints one JSON line: t_accepted (the 202 that created or joined the job, epoch s), job, t_done
(post: the job seen done), t_served (the 200's body read whole), bytes, codes (count per status),
ok. A request every --poll seconds (default 0.05); the poll's wait is the client's, and counts in
the service's time as a real client's would."""
import http.client
import json
import sys
import time


def main():
    a = sys.argv[1:]
    opts = {"--timeout": 900.0, "--poll": 0.05}
    pos = []
    i = 0
    while i < len(a):
        if a[i] in opts:
            opts[a[i]] = float(a[i + 1])
            i += 2
        else:
            pos.append(a[i])
            i += 1
    mode, base, uid, profile = pos[:4]
    params = json.loads(pos[4]) if mode == "post" else None
    host, port = base.replace("http://", "").split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=30)
    codes = {}
    out = {"mode": mode, "profile": profile, "t_accepted": None, "job": None, "t_done": None,
           "t_served": None, "bytes": 0, "ok": False}
    deadline = time.time() + opts["--timeout"]
    poll = opts["--poll"]

    def req(method, path, body=None):
        nonlocal conn
        for attempt in range(3):
            try:
                hdr = {"Content-Type": "application/json"} if body is not None else {}
                conn.request(method, path, body=body, headers=hdr)
                r = conn.getresponse()
                data = r.read()
                codes[r.status] = codes.get(r.status, 0) + 1
                return r, data
            except (http.client.HTTPException, OSError):
                conn.close()
                conn = http.client.HTTPConnection(host, int(port), timeout=30)
                if attempt == 2:
                    raise
        return None, b""

    mesh = "/api/v1/series/%s/mesh?profile=%s" % (uid, profile)
    try:
        if mode == "get":
            while time.time() < deadline:
                r, data = req("GET", mesh)
                if r.status == 200:  # already done
                    out["t_served"] = time.time()
                    out["bytes"] = len(data)
                    out["ok"] = True
                    break
                if r.status == 202:
                    out["t_accepted"] = time.time()
                    out["job"] = int(r.getheader("Location").rsplit("/", 1)[1])
                    break
                if r.status != 409:
                    out["error"] = "%d %s" % (r.status, data[:300].decode("utf-8", "replace"))
                    break
                time.sleep(poll)
        else:
            body = json.dumps({"profile": profile, "params": params})
            while time.time() < deadline:
                r, data = req("POST", "/api/v1/series/%s/jobs" % uid, body)
                if r.status == 202:
                    out["t_accepted"] = time.time()
                    out["job"] = int(r.getheader("Location").rsplit("/", 1)[1])
                    break
                if r.status != 409:
                    out["error"] = "POST %d %s" % (r.status, data[:300].decode("utf-8", "replace"))
                    break
                time.sleep(poll)
        # the job named by the 202's Location, until done; then the mesh
        while out["job"] is not None and not out["ok"] and time.time() < deadline:
            r, data = req("GET", "/api/v1/jobs/%d" % out["job"])
            st = json.loads(data).get("state") if r.status == 200 else None
            if st == "done":
                out["t_done"] = time.time()
                r, data = req("GET", mesh)
                if r.status == 200:
                    out["t_served"] = time.time()
                    out["bytes"] = len(data)
                    out["ok"] = True
                else:
                    out["error"] = "GET mesh after done: %d" % r.status
                break
            if st in ("failed", "cancelled") or r.status != 200:
                out["error"] = "job %s: %s" % (out["job"], data[:300].decode("utf-8", "replace"))
                break
            time.sleep(poll)
        if not out["ok"] and "error" not in out:
            out["error"] = "timed out after %.0f s" % opts["--timeout"]
    except Exception as e:  # the bench prints the failure and goes on with the other rows
        out["error"] = "%s: %s" % (type(e).__name__, e)
    out["codes"] = {str(k): v for k, v in sorted(codes.items())}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
