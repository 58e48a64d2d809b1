#!/usr/bin/env bash
# api_abuse: header floods, connection floods and slow clients against a real tetrapacsd on
# loopback, with raw python3 sockets (curl tidies requests up; these must not be tidy). Checked:
# 10,000 header lines and one 1 MiB header are answered 431 by libmicrohttpd within 2 s and
# closed, a 100 kB request line 414; 2,000 idle connections from 127.0.0.1 leave at most
# HTTP_CONN_PER_IP (64) open while a client from 127.0.0.2 gets health 200, and 127.0.0.1 is
# served again once it lets go; 640 from ten addresses (64 each) fill the 512 in all, a 641st
# waits unanswered until 200 of them close, then is answered at once (under MHD_USE_EPOLL a
# full worker kept its closed connections and this failed); with --http-timeout-s 2 a
# connection that sends nothing, one whose header bytes stop coming for longer than that
# (slowloris; bytes 1.5 s apart keep it: the timeout counts inactivity), one that never
# finishes its body and one that stops reading a 64 MiB file are all closed within the
# timeout + 2 s. After each case health answers 200 and the server process is alive.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

# A viewer bundle with one large asset: file answers (masks, meshes, instances, the viewer's
# files) all leave through the same descriptor response of server/http.c. Sparse: no disk used.
mkdir -p "$TP_TMP/viewer/assets"
echo '<!doctype html><title>t</title>' > "$TP_TMP/viewer/index.html"
truncate -s 64M "$TP_TMP/viewer/assets/big.bin"

cat > "$TP_TMP/abuse.py" <<'EOF'
import json, os, socket, sys, threading, time

port, pid, timeout, phase = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
fails = []


def log(msg):
    print("  " + msg, flush=True)


def check(ok, what):
    log(("ok: " if ok else "FAIL: ") + what)
    if not ok:
        fails.append(what)


def conn(src="127.0.0.1", rcvbuf=None):
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    if rcvbuf:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    s.bind((src, 0))
    s.connect(("127.0.0.1", port))
    return s


def read_all(s, limit=10.0):
    """Everything until EOF or reset (bytes, how it ended)."""
    s.settimeout(limit)
    out = b""
    try:
        while True:
            b = s.recv(65536)
            if not b:
                return out, "eof"
            out += b
    except ConnectionResetError:
        return out, "reset"
    except socket.timeout:
        return out, "open"


def status(raw):
    try:
        return int(raw.split(b" ", 2)[1])
    except (IndexError, ValueError):
        return None


def healthy(src="127.0.0.2", what=""):
    """GET /api/v1/health from src: 200 with its JSON, and the server process alive."""
    alive = True
    try:
        os.kill(pid, 0)
    except OSError:
        alive = False
    code, t0 = None, time.time()
    try:
        s = conn(src)
        s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n")
        raw, _ = read_all(s, 5)
        s.close()
        code = status(raw)
        json.loads(raw.split(b"\r\n\r\n", 1)[1])
    except Exception as e:  # noqa: BLE001 (the message names what went wrong)
        code = "%s (%s)" % (code, e)
    check(alive and code == 200, "after %s: health from %s 200 in %.2f s (got %s), server alive %s"
          % (what, src, time.time() - t0, code, alive))


def flood_request(name, data, want):
    """Sends data (in a thread: the server may close before it is all sent) and reads the answer."""
    s = conn()
    t0 = time.time()

    def send():
        try:
            s.sendall(data)
        except OSError:
            pass  # closed by the server mid-send: its answer is already on the way
    th = threading.Thread(target=send)
    th.start()
    raw, end = read_all(s, 10)
    dt = time.time() - t0
    th.join()
    s.close()
    head = raw.split(b"\r\n\r\n", 1)[0].decode("latin-1")
    check(status(raw) in want and dt < 2.0 and end in ("eof", "reset") and "Connection: close" in head,
          "%s (%d bytes): %s in %.3f s, then %s" % (name, len(data), head.splitlines()[0] if head else "nothing",
                                                     dt, end))
    healthy(what=name)


def dropped(name, s, since):
    """The server closes s (no answer) within timeout + 2 s of `since`."""
    raw, end = read_all(s, timeout + 5)
    dt = time.time() - since
    check(end in ("eof", "reset") and status(raw) in (None, 408) and dt <= timeout + 2,
          "%s: closed by the server after %.2f s (timeout %g s), %d bytes answered" % (name, dt, timeout, len(raw)))
    s.close()
    healthy(what=name)


if phase == "headers":
    hdrs = b"".join(b"X-Flood-%d: y\r\n" % i for i in range(10000))
    flood_request("10,000 headers", b"GET /api/v1/health HTTP/1.1\r\nHost: t\r\n" + hdrs + b"\r\n", (431,))
    flood_request("one 1 MiB header", b"GET /api/v1/health HTTP/1.1\r\nHost: t\r\nX-Big: " + b"a" * (1 << 20)
                  + b"\r\n\r\n", (431, 413))
    flood_request("100 kB request line", b"GET /api/v1/health?q=" + b"a" * 100000 + b" HTTP/1.1\r\nHost: t\r\n\r\n",
                  (414, 431))

elif phase == "flood":
    t0 = time.time()
    socks = [conn() for _ in range(2000)]
    time.sleep(1.0)
    kept = 0
    for s in socks:
        s.setblocking(False)
        try:
            if s.recv(1) != b"":
                kept += 1  # an answer to nothing: would be wrong, counted as kept
        except BlockingIOError:
            kept += 1
        except ConnectionResetError:
            pass
    check(1 <= kept <= 64, "2,000 idle connections from 127.0.0.1: %d kept open by the server (per-IP limit 64), "
          "%.2f s" % (kept, time.time() - t0))
    healthy("127.0.0.2", "the flood, while it holds")
    s = conn()
    s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: t\r\n\r\n")
    raw, end = read_all(s, 5)
    check(status(raw) is None and end != "open", "127.0.0.1 over its limit is closed unanswered (%s)" % end)
    for s in socks:
        s.close()
    time.sleep(0.5)
    healthy("127.0.0.1", "the flood, let go")

    # 640 from ten addresses, each under its own limit: past the 512 in all a new connection waits
    # in the listen queue, unanswered, until one of the 512 closes
    socks = [conn("127.0.0.%d" % a) for a in range(10, 20) for _ in range(64)]
    time.sleep(0.5)
    w = conn("127.0.0.2")
    w.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n")
    raw, end = read_all(w, 1.5)
    check(raw == b"" and end == "open", "640 connections from 10 addresses: a 641st waits unanswered (%s after "
          "1.5 s, %d bytes)" % (end, len(raw)))
    t0 = time.time()
    for s in socks[:200]:
        s.close()
    raw, end = read_all(w, 5)
    check(status(raw) == 200 and time.time() - t0 < 2.0, "200 of them closed: the waiting one answered %s in %.2f s"
          % (status(raw), time.time() - t0))
    w.close()
    for s in socks[200:]:
        s.close()
    time.sleep(0.5)
    healthy("127.0.0.1", "640 connections, let go")

elif phase == "slow":
    s = conn()
    dropped("idle connection (sends nothing)", s, time.time())

    s = conn()
    s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: t\r\nX-Slow: ")
    # a byte every 1.5 s (under the timeout: each byte is activity, the connection stays), then
    # a byte every 3 s (over it)
    last, n, end = time.time(), 0, "open"
    gaps = [0.75 * timeout] * 3 + [1.5 * timeout] * 3
    while n < len(gaps):
        s.settimeout(gaps[n])
        try:
            if s.recv(4096) == b"":
                end = "eof"
                break
        except socket.timeout:
            try:
                s.send(b"a")
                last, n = time.time(), n + 1
            except OSError:
                end = "reset"
                break
        except ConnectionResetError:
            end = "reset"
            break
    dt = time.time() - last
    check(end != "open" and n >= 3 and dt <= timeout + 2, "slowloris (header bytes 1.5 s apart, then 3 s): %d "
          "bytes trickled, closed %.2f s after the last" % (n, dt))
    s.close()
    healthy(what="slowloris")

    s = conn()
    s.sendall(b"POST /api/v1/jobs HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\nContent-Length: 100"
              b"\r\n\r\n{\"series\":")
    dropped("unfinished body (10 of 100 bytes)", s, time.time())

    size = 64 << 20
    s = conn(rcvbuf=4096)
    s.sendall(b"GET /assets/big.bin HTTP/1.1\r\nHost: t\r\n\r\n")
    got = 0
    s.settimeout(5)
    while got < 65536:
        b = s.recv(65536)
        if not b:
            break
        got += len(b)
    t0 = time.time()
    time.sleep(timeout + 2)  # a reader that stopped
    rest, end = read_all(s, 10)
    check(end in ("eof", "reset") and got + len(rest) < size,
          "reader that stopped after %d bytes of a 64 MiB file: closed by the server (%s) with %d bytes sent "
          "in all, drained %.2f s after it stopped" % (got, end, got + len(rest), time.time() - t0))
    s.close()
    healthy(what="stopped reader")

sys.exit(1 if fails else 0)
EOF

# Phase 1, the default timeout (30 s: the flood's connections stay idle while they are counted).
tp_start_server "$TP_TMP/data"
tp_log "header floods"
"$TP_PY" "$TP_TMP/abuse.py" "$TP_HTTP_PORT" "$TP_SERVER_PID" 30 headers || tp_fail "header floods"
tp_log "connection flood"
"$TP_PY" "$TP_TMP/abuse.py" "$TP_HTTP_PORT" "$TP_SERVER_PID" 30 flood || tp_fail "connection flood"
tp_stop_server

# Phase 2, a 2 s timeout: slow clients.
tp_start_server "$TP_TMP/data" --http-timeout-s 2 --viewer-dir "$TP_TMP/viewer"
tp_log "slow clients (http_timeout_s 2)"
"$TP_PY" "$TP_TMP/abuse.py" "$TP_HTTP_PORT" "$TP_SERVER_PID" 2 slow || tp_fail "slow clients"
tp_stop_server
grep -q 'Server reached connection limit' "$TP_TMP"/server.*.log ||
  tp_fail "the server log does not name the refused connections"
tp_log "api_abuse passed"
