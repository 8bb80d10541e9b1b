#!/usr/bin/env python3
"""Hostile traffic against a running gearbox-diag on loopback; `scripts/stress` starts it.

Phases, each bounded in count and time, while a prober asks GET /health every 0.5 s on a new
connection (a failure: no 200 within 2 s):
  1. bad inputs: malformed requests of every kind, each must get a 4xx (or 503) quickly;
  2. slowloris: SLOW connections that send their headers one line a second;
  3. trickle: TRICKLE connections that announce a 1 MB body and send a byte every 2 s;
  4. big bodies: BIG concurrent /diagnose batches of about BIG_MB MB each.
The server's RSS (from /proc) is sampled every 0.1 s: before, peak, and settled (SETTLE_S after
the last phase). Prints one `RESULT key=value ...` line; exits 1 on any failure.
Usage: stress.py HOST:PORT SERVER_PID (sizes from the environment, see `scripts/stress`).
"""

import http.client
import json
import os
import resource
import selectors
import socket
import sys
import threading
import time

ADDR, PID = sys.argv[1], int(sys.argv[2])
HOST, PORT = ADDR.rsplit(":", 1)[0], int(ADDR.rsplit(":", 1)[1])
SLOW = int(os.environ.get("STRESS_SLOW", "1100"))
SLOW_S = float(os.environ.get("STRESS_SLOW_S", "15"))
TRICKLE = int(os.environ.get("STRESS_TRICKLE", "1100"))
# Long enough for the server to answer every trickle (408 after the body read timeout, 503 after
# the request timeout for those still waiting), so the next phase starts on an idle server.
TRICKLE_S = float(os.environ.get("STRESS_TRICKLE_S", "35"))
BIG = int(os.environ.get("STRESS_BIG", "60"))
BIG_MB = float(os.environ.get("STRESS_BIG_MB", "15"))
SETTLE_S = float(os.environ.get("STRESS_SETTLE_S", "10"))
OPEN_PER_S = int(os.environ.get("STRESS_OPEN_PER_S", "400"))

failures = []
lock = threading.Lock()


def fail(what):
    with lock:
        failures.append(what)


def rss_mb():
    with open(f"/proc/{PID}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return 0.0


class Sampler(threading.Thread):
    """RSS every 0.1 s and GET /health every 0.5 s until stopped."""

    def __init__(self):
        super().__init__(daemon=True)
        self.stop = threading.Event()
        self.peak = 0.0
        self.probes = 0
        self.probe_failures = 0
        self.slowest_probe_s = 0.0

    def probe(self):
        started = time.monotonic()
        try:
            conn = http.client.HTTPConnection(HOST, PORT, timeout=2)
            conn.request("GET", "/health")
            ok = conn.getresponse().status == 200
            conn.close()
        except OSError:
            ok = False
        self.probes += 1
        self.slowest_probe_s = max(self.slowest_probe_s, time.monotonic() - started)
        if not ok:
            self.probe_failures += 1

    def run(self):
        next_probe = time.monotonic()
        while not self.stop.is_set():
            self.peak = max(self.peak, rss_mb())
            if time.monotonic() >= next_probe:
                next_probe += 0.5
                threading.Thread(target=self.probe, daemon=True).start()
            time.sleep(0.1)


def request(method, path, body=b"", headers=None, timeout=30):
    conn = http.client.HTTPConnection(HOST, PORT, timeout=timeout)
    conn.request(method, path, body=body, headers=headers or {})
    response = conn.getresponse()
    data = response.read()
    conn.close()
    return response.status, data


def raw(data, timeout=10):
    """Sends raw bytes, returns the status line's code (0 when the server just closes)."""
    with socket.create_connection((HOST, PORT), timeout=timeout) as s:
        try:
            s.sendall(data)
        except OSError:
            pass
        received = b""
        try:
            while b"\r\n" not in received:
                chunk = s.recv(4096)
                if not chunk:
                    break
                received += chunk
        except OSError:
            pass
    parts = received.split(b" ", 2)
    return int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else 0


def bad_inputs(record):
    """Every malformed request once; each must get a 4xx or 503 in time (0 = closed: allowed
    only for framing the HTTP layer cannot answer)."""
    json_headers = {"Content-Type": "application/json"}
    huge = dict(record)
    huge["channels"] = [dict(c, samples=[1e308] * 4000) for c in record["channels"]]
    tiny = dict(record)
    tiny["channels"] = [dict(c, samples=c["samples"][:10]) for c in record["channels"]]
    spike = json.loads(json.dumps(record))
    spike["channels"][0]["samples"][100] = 1e160
    cases = [
        ("POST", "/diagnose", b"", json_headers),
        ("POST", "/diagnose", b"{", json_headers),
        ("POST", "/diagnose", b"[]", json_headers),
        ("POST", "/diagnose", b"null", json_headers),
        ("POST", "/diagnose", b'{"channels": NaN}', json_headers),
        ("POST", "/diagnose", b'{"samples": [1e999]}', json_headers),
        ("POST", "/diagnose", b"[" * 10000 + b"]" * 10000, json_headers),
        ("POST", "/diagnose", json.dumps(record).encode(), {"Content-Type": "text/plain"}),
        ("POST", "/diagnose", json.dumps(huge).encode(), json_headers),
        ("POST", "/diagnose", json.dumps(spike).encode(), json_headers),
        ("POST", "/diagnose", json.dumps({"records": []}).encode(), json_headers),
        ("POST", "/diagnose", json.dumps({"records": [tiny] * 1001}).encode(), json_headers),
        ("POST", "/diagnose?model=../../etc", json.dumps(record).encode(), json_headers),
        ("POST", "/diagnose?model=nope", json.dumps(record).encode(), json_headers),
        ("POST", "/simulate", b"[1, 2]", json_headers),
        ("POST", "/simulate", b'{"duration_s": 1e9}', json_headers),
        ("POST", "/simulate", b'{"crack_depth_mm": -1}', json_headers),
        ("GET", "/simulate?duration_s=-1", b"", {}),
        ("GET", "/simulate?sample_rate_hz=1e12", b"", {}),
        ("DELETE", "/diagnose", b"", {}),
        ("GET", "/admin/jobs", b"", {"Authorization": "Bearer wrong"}),
        ("GET", "/admin/models/%2e%2e/versions", b"", {"Authorization": "Bearer wrong"}),
        ("GET", "/nowhere", b"", {}),
    ]
    tried = 0
    for method, path, body, headers in cases:
        tried += 1
        try:
            status, data = request(method, path, body, headers, timeout=20)
        except OSError as e:
            fail(f"bad input {method} {path}: {e}")
            continue
        if not (400 <= status < 500 or status == 503):
            fail(f"bad input {method} {path}: {status} {data[:200]!r}")
    raw_cases = [
        b"GARBAGE\r\n\r\n",
        b"GET / HTTP/9.9\r\n\r\n",
        b"GET /" + b"a" * 100000 + b" HTTP/1.1\r\nHost: x\r\n\r\n",
        b"GET /health HTTP/1.1\r\nHost: x\r\nX: " + b"a" * 200000 + b"\r\n\r\n",
        b"POST /diagnose HTTP/1.1\r\nHost: x\r\nContent-Length: -1\r\n\r\n",
        b"POST /diagnose HTTP/1.1\r\nHost: x\r\nContent-Length: 99999999999\r\n"
        b"Content-Type: application/json\r\n\r\n{",
        b"POST /diagnose HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n"
        b"Content-Type: application/json\r\n\r\nzz\r\n",
        b"POST /diagnose HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\n"
        b"Transfer-Encoding: chunked\r\n\r\n0\r\n\r\n",
    ]
    for data in raw_cases:
        tried += 1
        try:
            status = raw(data)
        except OSError as e:
            fail(f"raw bad input {data[:40]!r}: {e}")
            continue
        if not (status == 0 or 400 <= status < 500 or status == 503):
            fail(f"raw bad input {data[:40]!r}: {status}")
    return tried


def hold(count, head, step, every_s, seconds):
    """Opens `count` connections (at most OPEN_PER_S a second), sends `head`, then `step` on
    each every `every_s` for `seconds`. Returns (opened, peak held, answered, closed by server)."""
    sel = selectors.DefaultSelector()
    open_now = {}
    opened = answered = closed = peak = 0
    started = time.monotonic()
    next_step = started + every_s
    while time.monotonic() - started < seconds:
        if opened < count:
            for _ in range(max(1, OPEN_PER_S // 20)):
                if opened >= count:
                    break
                try:
                    s = socket.create_connection((HOST, PORT), timeout=2)
                    s.sendall(head)
                    s.setblocking(False)
                    sel.register(s, selectors.EVENT_READ)
                    open_now[s.fileno()] = s
                except OSError:
                    closed += 1
                opened += 1
        for key, _ in sel.select(timeout=0.05):
            s = key.fileobj
            try:
                data = s.recv(4096)
            except OSError:
                data = b""
            if data:
                answered += 1
            sel.unregister(s)
            open_now.pop(s.fileno(), None)
            s.close()
            closed += 1
        peak = max(peak, len(open_now))
        if time.monotonic() >= next_step:
            next_step += every_s
            for s in list(open_now.values()):
                try:
                    s.send(step)
                except OSError:
                    pass
    for s in open_now.values():
        s.close()
    return opened, peak, answered, closed


def big_bodies(record):
    """BIG concurrent batches of about BIG_MB MB; returns their statuses."""
    one = len(json.dumps(record))
    copies = max(1, int(BIG_MB * 1e6 / one))
    body = json.dumps({"records": [record] * copies}).encode()
    statuses = []

    def send():
        try:
            status, _ = request("POST", "/diagnose", body, {"Content-Type": "application/json"},
                                timeout=90)
        except (BrokenPipeError, ConnectionResetError):
            # Answered (503 after the request timeout) and closed before the whole body was sent.
            status = "reset"
        except OSError as e:
            status = f"error:{type(e).__name__}"
        with lock:
            statuses.append(status)

    threads = [threading.Thread(target=send) for _ in range(BIG)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    return len(body), copies, statuses


def main():
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = max(SLOW, TRICKLE) + 256
    if soft < want:
        resource.setrlimit(resource.RLIMIT_NOFILE, (min(want, hard), hard))
    _, record = request("GET", "/simulate?seed=1&snr_db=30&duration_s=1")
    record = json.loads(record)
    rss_before = rss_mb()
    sampler = Sampler()
    sampler.start()
    t0 = time.monotonic()
    tried = bad_inputs(record)
    t_bad = time.monotonic() - t0
    slow = hold(SLOW, b"GET /health HTTP/1.1\r\nHost: slowloris\r\n", b"X-Slow: 1\r\n", 1.0,
                SLOW_S)
    trickle = hold(TRICKLE,
                   b"POST /diagnose HTTP/1.1\r\nHost: trickle\r\nContent-Type: application/json"
                   b"\r\nContent-Length: 1000000\r\n\r\n", b" ", 2.0, TRICKLE_S)
    body_bytes, copies, statuses = big_bodies(record)
    time.sleep(SETTLE_S)
    rss_settled = rss_mb()
    sampler.stop.set()
    sampler.join()
    time.sleep(2.5)  # the last probes finish
    for s in statuses:
        if s not in (200, 429, 503, "reset"):
            fail(f"big body: {s}")
    if sampler.probe_failures:
        fail(f"{sampler.probe_failures} health probes failed")
    counts = {}
    for s in statuses:
        counts[str(s)] = counts.get(str(s), 0) + 1
    print(
        f"RESULT bad_inputs_tried={tried} bad_inputs_s={t_bad:.1f} "
        f"slowloris_opened={slow[0]} slowloris_held_peak={slow[1]} "
        f"slowloris_closed_by_server={slow[3]} "
        f"trickle_opened={trickle[0]} trickle_held_peak={trickle[1]} "
        f"trickle_answered={trickle[2]} "
        f"big_bodies={BIG}x{body_bytes / 1e6:.1f}MB({copies}_records) "
        f"big_statuses={json.dumps(counts, separators=(',', ':'))} "
        f"health_probes={sampler.probes} health_probe_failures={sampler.probe_failures} "
        f"slowest_probe_s={sampler.slowest_probe_s:.2f} "
        f"rss_before_mb={rss_before:.0f} rss_peak_mb={sampler.peak:.0f} "
        f"rss_settled_mb={rss_settled:.0f} failures={len(failures)}"
    )
    for f in failures[:20]:
        print(f"FAILURE {f}", file=sys.stderr)
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
