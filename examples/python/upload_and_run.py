"""Talk to a fingerlab rig from Python with the official zenoh package only.

    pip install eclipse-zenoh==1.10.2
    python3 examples/python/upload_and_run.py --endpoint tcp/127.0.0.1:7447 --rig twin

Uploads a staircase, starts a run, prints the angles, then fetches the
recorded run from the server and prints its RMSE.
"""

import argparse
import json
import math
import queue
import sys

import zenoh


def command(session, rig, name, payload):
    """Send a command (a zenoh query); return the reply, or exit with its code and sentence."""
    for reply in session.get(f"fingerlab/{rig}/cmd/{name}", payload=payload, timeout=10.0):
        if reply.ok is None:
            sys.exit(f"cmd/{name}: error reply {reply.err.payload.to_string()}")
        answer = json.loads(reply.ok.payload.to_string())
        if not answer["ok"]:
            sys.exit(f"cmd/{name} refused: {answer['message']} ({answer['code']})")
        return answer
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
    args = ap.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([args.endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        staircase = "t_s,angle_rad\n0,0.4\n0.99,0.4\n1,0.8\n1.99,0.8\n2,1.2\n3,1.2\n"
        command(session, args.rig, "reference", staircase)

        angles = queue.Queue()
        sub = session.declare_subscriber(f"fingerlab/{args.rig}/angle", lambda s: angles.put(json.loads(s.payload.to_string())))
        started = command(session, args.rig, "run", json.dumps({"schema": 1, "action": "start", "label": "python example"}))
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
