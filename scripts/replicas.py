#!/usr/bin/env python3
"""Drives three replicas on one store; `scripts/replicas` starts them and says what is checked.

Usage: replicas.py TOKEN NEW_VERSION VICTIM_PID ADDR0 ADDR1 ADDR2
Prints RESULT lines; exits 1 on any failure.
"""

import http.client
import json
import os
import signal
import sys
import threading
import time

TOKEN, VERSION, VICTIM = sys.argv[1], sys.argv[2], int(sys.argv[3])
ADDRS = sys.argv[4:7]
LEASE_S = 3.0
failures = []


def request(addr, method, path, body=None, admin=False, timeout=30):
    host, port = addr.rsplit(":", 1)
    conn = http.client.HTTPConnection(host, int(port), timeout=timeout)
    headers = {"content-type": "application/json"} if body is not None else {}
    if admin:
        headers["authorization"] = f"Bearer {TOKEN}"
    data = json.dumps(body).encode() if body is not None else None
    conn.request(method, path, body=data, headers=headers)
    response = conn.getresponse()
    text = response.read()
    conn.close()
    return response.status, (json.loads(text) if text else None)


def served(addr):
    return request(addr, "GET", "/model")[1]["version"]


def fail(message):
    print(f"scripts/replicas: {message}", file=sys.stderr)
    failures.append(message)


# --- activation through replica 0 under load across all three ---------------------------------
status, record = request(ADDRS[0], "GET", "/simulate?duration_s=0.5&seed=3&crack_depth_mm=3.1")
if status != 200:
    fail(f"GET /simulate: {status} {record}")
    sys.exit(1)
before = [served(a) for a in ADDRS]
if len(set(before)) != 1 or before[0] == VERSION:
    fail(f"replicas should start on one model, not the new one: {before}")

stop = threading.Event()
counts = {"ok": 0, "failed": 0}
by_version = {}
lock = threading.Lock()


def load(k):
    i = 0
    while not stop.is_set():
        addr = ADDRS[(k + i) % 3]
        i += 1
        try:
            status, body = request(addr, "POST", "/diagnose", record, timeout=20)
        except OSError as e:
            status, body = None, str(e)
        with lock:
            if status == 200:
                counts["ok"] += 1
                v = body.get("model", {}).get("version", "?") if isinstance(body, dict) else "?"
                by_version[v] = by_version.get(v, 0) + 1
            else:
                counts["failed"] += 1
                if counts["failed"] <= 3:
                    print(f"failed request to {addr}: {status} {body}", file=sys.stderr)


threads = [threading.Thread(target=load, args=(k,), daemon=True) for k in range(3)]
for t in threads:
    t.start()
time.sleep(2.0)
t0 = time.monotonic()
status, body = request(ADDRS[0], "POST", f"/admin/models/{VERSION}/activate", admin=True)
if status != 200:
    fail(f"activate through replica 0: {status} {body}")
switched = {}
while len(switched) < 3 and time.monotonic() - t0 < 5.0:
    for k, addr in enumerate(ADDRS):
        if k not in switched and served(addr) == VERSION:
            switched[k] = time.monotonic() - t0
    time.sleep(0.05)
time.sleep(2.0)
stop.set()
for t in threads:
    t.join()
for k in range(3):
    if k not in switched:
        fail(f"replica {k} never served {VERSION}")
    elif switched[k] > 2.0:
        fail(f"replica {k} served {VERSION} after {switched[k]:.2f} s (> 2 s)")
if counts["failed"]:
    fail(f"{counts['failed']} failed requests during the activation")
models = [request(a, "GET", "/model")[1] for a in ADDRS]
if any(m != models[0] for m in models):
    fail(f"GET /model differs between replicas: {models}")
print(
    "RESULT activation switched_s="
    + ",".join(f"{switched.get(k, float('nan')):.2f}" for k in range(3))
    + f" requests={counts['ok'] + counts['failed']} failed={counts['failed']}"
    + " answered_by=" + ",".join(f"{v}:{n}" for v, n in sorted(by_version.items()))
)

# --- a replica killed mid-retrain ---------------------------------------------------------------
status, job = request(
    ADDRS[1], "POST", "/admin/retrain", {"seed": 5, "runs_per_class": 100, "record_s": 1.0},
    admin=True,
)
if status != 202:
    fail(f"retrain on replica 1: {status} {job}")
    sys.exit(1)
job_id = job["id"]
status, body = request(ADDRS[2], "POST", "/admin/retrain", {"seed": 6}, admin=True)
if status != 409 or job_id not in body.get("detail", ""):
    fail(f"a second retrain on replica 2 should be 409 naming {job_id}: {status} {body}")
status, seen = request(ADDRS[0], "GET", f"/admin/jobs/{job_id}", admin=True)
if status != 200 or seen["state"] != "running":
    fail(f"replica 0 should show replica 1's job running: {status} {seen}")
time.sleep(1.5)
os.kill(VICTIM, signal.SIGKILL)
killed = time.monotonic()
state, error = "running", ""
while time.monotonic() - killed < LEASE_S + 10:
    status, seen = request(ADDRS[0], "GET", f"/admin/jobs/{job_id}", admin=True)
    state, error = seen["state"], seen.get("error", "")
    if state != "running":
        break
    time.sleep(0.1)
lapsed_s = time.monotonic() - killed
if state != "failed" or "lease" not in error:
    fail(f"the killed replica's job should read failed by its lease: {state} {error}")
elif lapsed_s > LEASE_S + 1.5:
    fail(f"the job read failed {lapsed_s:.2f} s after the kill (lease {LEASE_S} s)")
after = [served(a) for k, a in enumerate(ADDRS) if k != 1]
if any(v != VERSION for v in after):
    fail(f"the active model changed: {after}")
# The lease is free: replica 2 may start a job, and replica 0 cancels it through the store.
status, job = request(ADDRS[2], "POST", "/admin/retrain", {"seed": 7, "runs_per_class": 100}, admin=True)
if status != 202:
    fail(f"a retrain on replica 2 after the lapse: {status} {job}")
else:
    status, body = request(ADDRS[0], "DELETE", f"/admin/jobs/{job['id']}", admin=True)
    if status != 202:
        fail(f"cancel through replica 0: {status} {body}")
    started = time.monotonic()
    while time.monotonic() - started < 30:
        state = request(ADDRS[2], "GET", f"/admin/jobs/{job['id']}", admin=True)[1]["state"]
        if state != "running":
            break
        time.sleep(0.1)
    if state != "cancelled":
        fail(f"the job cancelled through replica 0 ended {state}")
    else:
        print(f"RESULT cross_replica_cancel_s={time.monotonic() - started:.2f}")
print(f"RESULT killed_replica_job=failed read_failed_after_s={lapsed_s:.2f} lease_s={LEASE_S}")
print(f"RESULT failures={len(failures)}")
sys.exit(1 if failures else 0)
