"""Talk to a fingerlab rig from Python with the official zenoh package only.

    pip install eclipse-zenoh==1.10.2
    python3 examples/python/upload_and_run.py --endpoint tcp/127.0.0.1:7447 --rig twin

Uploads a staircase, starts a run, prints the angles, then fetches the
recorded run from the server and prints its RMSE.

With a token (--token or FINGERLAB_TOKEN) every command carries a proof made
with it and the token itself is never sent; only replies the rig proved with
the same key are taken (docs/ZENOH.md, Access). The standard library does it:
hashlib and hmac.
"""

import argparse
import hashlib
import hmac
import json
import math
import os
import queue
import socket
import sys
import time

import zenoh


def proof(token, key_expr, client, host, payload):
    """The command proof of docs/ZENOH.md: an HMAC-SHA256 keyed by SHA-256(token)."""
    key = hashlib.sha256(token.encode()).digest()
    key_id = hashlib.sha256(b"fingerlab/key-id/v1\n" + key).hexdigest()[:16]
    ts_ms = int(time.time() * 1000)
    nonce = os.urandom(16).hex()
    digest = hashlib.sha256(payload.encode() if isinstance(payload, str) else payload).hexdigest()
    lines = ["fingerlab/cmd/v1", key_expr, client, host or "", str(ts_ms), nonce, digest]
    mac = hmac.new(key, "\n".join(lines).encode(), hashlib.sha256).hexdigest()
    att = {"v": 1, "client": client, "key_id": key_id, "ts_ms": ts_ms, "nonce": nonce, "mac": mac}
    if host:
        att["host"] = host
    return key, nonce, json.dumps(att)


def proven(key, key_expr, nonce, reply):
    """Whether the rig proved this reply (an attachment {"v":1,"nonce":..,"mac":..})."""
    att = reply.ok.attachment
    if att is None:
        return False
    try:
        p = json.loads(att.to_string())
    except ValueError:
        return False
    body = reply.ok.payload.to_bytes()
    lines = ["fingerlab/reply/v1", key_expr, nonce, hashlib.sha256(body).hexdigest()]
    want = hmac.new(key, "\n".join(lines).encode(), hashlib.sha256).hexdigest()
    return p.get("v") == 1 and p.get("nonce") == nonce and hmac.compare_digest(str(p.get("mac", "")), want)


def command(session, rig, name, payload, token=None, client="python-example"):
    """Send a command (a zenoh query); return the reply, or exit with its code and sentence."""
    key_expr = f"fingerlab/{rig}/cmd/{name}"
    options = {"payload": payload, "timeout": 10.0}
    key = nonce = None
    if token:
        key, nonce, att = proof(token, key_expr, client, socket.gethostname(), payload)
        # every queryable on the key is asked, and only the rig's proven reply is taken
        options.update(attachment=att, target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE)
    unproven = 0
    auth_refusal = None
    for reply in session.get(key_expr, **options):
        if reply.ok is None:
            if token:
                unproven += 1
                continue
            sys.exit(f"cmd/{name}: error reply {reply.err.payload.to_string()}")
        answer = json.loads(reply.ok.payload.to_string())
        if token and not proven(key, key_expr, nonce, reply):
            # the rig cannot prove a refusal of an unknown token; keep it to
            # report if nothing proven comes (a forgery can only deny)
            if not answer.get("ok", True) and str(answer.get("code", "")).startswith("auth."):
                auth_refusal = auth_refusal or answer
            unproven += 1
            continue
        if not answer["ok"]:
            sys.exit(f"cmd/{name} refused: {answer['message']} ({answer['code']})")
        return answer
    if auth_refusal:
        sys.exit(f"cmd/{name} refused: {auth_refusal['message']} ({auth_refusal['code']})")
    if unproven:
        sys.exit(f"cmd/{name}: {unproven} replies, none proven by the rig (a peer that is not the rig answered?)")
    sys.exit(f"cmd/{name}: no reply (is the server running?)")


def get(session, key):
    for reply in session.get(key, timeout=10.0):
        if reply.ok is not None:
            return reply.ok.payload.to_string()
    sys.exit(f"{key}: no reply")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--endpoint", default="tcp/127.0.0.1:7447")
    ap.add_argument("--rig", default="twin")
    ap.add_argument("--token", default=os.environ.get("FINGERLAB_TOKEN"), help="operator token (or FINGERLAB_TOKEN); never sent")
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([args.endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        staircase = "t_s,angle_rad\n0,0.4\n0.99,0.4\n1,0.8\n1.99,0.8\n2,1.2\n3,1.2\n"
        command(session, args.rig, "reference", staircase, args.token)

        angles = queue.Queue()
        sub = session.declare_subscriber(f"fingerlab/{args.rig}/angle", lambda s: angles.put(json.loads(s.payload.to_string())))
        started = command(session, args.rig, "run", json.dumps({"schema": 1, "action": "start", "label": "python example"}), args.token)
        run, planned, run_id = started["data"]["run"], started["data"]["planned_samples"], started["data"]["run_id"]
        print(f"run {run_id} started, {planned} samples")

        seen = 0
        while seen < planned:
            a = angles.get(timeout=10)
            if a["run"] == run:
                seen += 1
                print(f"t {a['run_t_s']:6.2f} s  reference {a['reference_rad']:.3f} rad  angle {a['angle_rad']:.3f} rad")
        sub.undeclare()

        # the recording, scored here: RMSE of error_rad
        manifest = json.loads(get(session, f"fingerlab/{args.rig}/runs/{run_id}"))["data"]
        while manifest["status"] == "running":
            manifest = json.loads(get(session, f"fingerlab/{args.rig}/runs/{run_id}"))["data"]
        rows = get(session, f"fingerlab/{args.rig}/runs/{run_id}/samples").splitlines()
        header = rows[0].split(",")
        errors = [float(r.split(",")[header.index("error_rad")]) for r in rows[1:]]
        rmse = math.sqrt(sum(e * e for e in errors) / len(errors))
        print(f"recorded {len(errors)} samples ({manifest['status']}), RMSE {rmse:.4f} rad")


if __name__ == "__main__":
    main()
