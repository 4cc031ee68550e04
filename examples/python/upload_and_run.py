"""Talk to a fingerlab rig from Python with the official zenoh package only.

    pip install eclipse-zenoh==1.10.2
    python3 examples/python/upload_and_run.py --endpoint tcp/127.0.0.1:7447 --rig twin

Uploads a staircase, starts a run, prints the angles, checks that every
sample of the run arrived (consecutive `seq`), then fetches the recorded run
from the server and prints its RMSE.

Through a lab's router over mutual TLS (docs/DEPLOY.md), with this client's
certificate from `fingerlab-server lab-certs`:

    python3 examples/python/upload_and_run.py --endpoint tls/10.0.0.1:7447 --rig finger1 \
        --tls-ca ca.pem --tls-cert ada.pem --tls-key ada.key

or with a zenoh configuration file (e.g. deploy/zenoh/client.json5; its
`connect` endpoints, when it has any, replace --endpoint): --zenoh-config FILE.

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
        if token:
            print(f"cmd/{name}: reply proven by the rig")
        return answer
    if auth_refusal:
        sys.exit(f"cmd/{name} refused: {auth_refusal['message']} ({auth_refusal['code']})")
    if unproven:
        sys.exit(f"cmd/{name}: {unproven} replies, none proven by the rig (a peer that is not the rig answered?)")
    sys.exit(f"cmd/{name}: no reply (is the server running?)")


def get(session, key, timeout=10.0):
    """A read: the first reply's payload. A query that ends with no reply long
    before its timeout never waited for the rig (zenoh 1.10 can end a query
    through a router at once while the rig's queryable is declared,
    eclipse-zenoh/zenoh#2767): it is asked again, every 100 ms for up to 2 s,
    as the CLI does (proto/src/retry.rs). Commands are never sent twice."""
    first = time.monotonic()
    while True:
        asked = time.monotonic()
        for reply in session.get(key, timeout=timeout):
            if reply.ok is not None:
                return reply.ok.payload.to_string()
            sys.exit(f"{key}: an error reply: {reply.err.payload.to_string()}")
        now = time.monotonic()
        if now - asked >= timeout / 2 or now - first + 0.1 >= min(2.0, timeout):
            sys.exit(f"{key}: no reply")
        time.sleep(0.1)


def zenoh_config(args):
    """A client session's configuration: --zenoh-config's file or an empty
    one, this client's endpoint, multicast scouting off, TLS files if given."""
    conf = zenoh.Config.from_file(args.zenoh_config) if args.zenoh_config else zenoh.Config()
    conf.insert_json5("mode", '"client"')
    try:
        listed = json.loads(conf.get_json("connect/endpoints"))
    except (ValueError, TypeError, zenoh.ZError):
        listed = None
    if not listed:
        conf.insert_json5("connect/endpoints", json.dumps([args.endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    tls = [args.tls_ca, args.tls_cert, args.tls_key]
    if any(tls):
        if not all(tls):
            sys.exit("--tls-ca, --tls-cert and --tls-key go together (mutual TLS)")
        for name, path in zip(["root_ca_certificate", "connect_certificate", "connect_private_key"], tls):
            if not os.path.isfile(path):
                sys.exit(f"{path}: not a readable file")
            conf.insert_json5(f"transport/link/tls/{name}", json.dumps(path))
        conf.insert_json5("transport/link/tls/enable_mtls", "true")
    return conf


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--endpoint", default="tcp/127.0.0.1:7447")
    ap.add_argument("--rig", default="twin")
    ap.add_argument("--token", default=os.environ.get("FINGERLAB_TOKEN"), help="operator token (or FINGERLAB_TOKEN); never sent")
    ap.add_argument("--zenoh-config", metavar="FILE.json5", help="a zenoh configuration file to open the session with")
    ap.add_argument("--tls-ca", metavar="CA.pem", help="the lab CA, for a tls/ endpoint (with --tls-cert and --tls-key)")
    ap.add_argument("--tls-cert", metavar="CERT.pem", help="this client's certificate")
    ap.add_argument("--tls-key", metavar="KEY.pem", help="this client's private key")
    args = ap.parse_args()
    if args.zenoh_config and any([args.tls_ca, args.tls_cert, args.tls_key]):
        sys.exit("--zenoh-config and --tls-* do not go together: put the TLS files in the configuration")

    with zenoh.open(zenoh_config(args)) as session:
        staircase = "t_s,angle_rad\n0,0.4\n0.99,0.4\n1,0.8\n1.99,0.8\n2,1.2\n3,1.2\n"
        command(session, args.rig, "reference", staircase, args.token)

        angles = queue.Queue()
        sub = session.declare_subscriber(f"fingerlab/{args.rig}/angle", lambda s: angles.put(json.loads(s.payload.to_string())))
        started = command(session, args.rig, "run", json.dumps({"schema": 1, "action": "start", "label": "python example"}), args.token)
        run, planned, run_id = started["data"]["run"], started["data"]["planned_samples"], started["data"]["run_id"]
        print(f"run {run_id} started, {planned} samples")

        seqs = []
        while len(seqs) < planned:
            try:
                a = angles.get(timeout=10)
            except queue.Empty:
                sys.exit(f"received {len(seqs)} of {planned} samples of run {run_id}, then nothing for 10 s")
            if a["run"] == run:
                seqs.append(a["seq"])
                print(f"t {a['run_t_s']:6.2f} s  reference {a['reference_rad']:.3f} rad  angle {a['angle_rad']:.3f} rad")
        sub.undeclare()
        gaps = [(p, n) for p, n in zip(seqs, seqs[1:]) if n != p + 1]
        if gaps:
            sys.exit(f"samples of run {run_id} missing or out of order: seq {gaps[:5]}")
        print(f"received {len(seqs)} of {planned} samples, seq {seqs[0]}..{seqs[-1]} gap-free")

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
