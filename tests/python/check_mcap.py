"""Reads a fingerlab run's run.mcap with an independent reader (the `mcap`
package from PyPI) and checks it against the run's own samples.csv and
manifest.json (tests/tests/e2e/recording.rs runs it; the README's test command
installs `mcap` and `jsonschema`).

    python3 check_mcap.py RUN_DIR complete   # a closed run: summary, every sample
    python3 check_mcap.py RUN_DIR cut        # a run cut by SIGKILL: streamed up to the cut

Checks:
- every message validates against its channel's JSON Schema (jsonschema);
- the angle, pressure and state messages of each step, joined, equal the CSV
  row of that step, float for float (complete: every row; cut: the CSV rows
  the MCAP has, and it has a prefix of them);
- log time = the manifest's started_at + the sample's t_s;
- camera frames are base64 JPEGs;
- the last fingerlab.manifest metadata equals manifest.json (complete only).
Prints one JSON line with what it found; exits non-zero on the first mismatch.
"""

import base64
import csv
import json
import sys
from datetime import datetime
from pathlib import Path

import jsonschema
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

SAMPLE_STREAMS = ("angle", "pressure", "state")


def fail(message):
    print(f"check_mcap: {message}", file=sys.stderr)
    sys.exit(1)


def messages_complete(path):
    """(schema, channel, message) of every message, via the summary and index."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            fail("a closed run's MCAP has no summary")
        out = [(s, c, m) for s, c, m in reader.iter_messages(log_time_order=False)]
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
    return out, metadata


def messages_streamed(path):
    """The same, read record by record from the start, stopping where the file is cut."""
    schemas, channels, out, metadata = {}, {}, [], []
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    out.append((schemas.get(channel.schema_id), channel, record))
                elif isinstance(record, Metadata):
                    metadata.append((record.name, dict(record.metadata)))
        except Exception as e:  # the cut: what came before stands
            print(f"check_mcap: the stream ends in {type(e).__name__} after {len(out)} messages (the cut)", file=sys.stderr)
    return out, metadata


def main():
    run = Path(sys.argv[1])
    mode = sys.argv[2] if len(sys.argv) > 2 else "complete"
    manifest = json.loads((run / "manifest.json").read_text())
    with open(run / "samples.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    csv_rows = {int(r[header.index("seq")]): {h: float(v) for h, v in zip(header, r)} for r in body}

    found, metadata = messages_complete(run / "run.mcap") if mode == "complete" else messages_streamed(run / "run.mcap")
    start_ns = round(datetime.fromisoformat(manifest["started_at"].replace("Z", "+00:00")).timestamp() * 1e9)

    validators, joined, topics, events, frames = {}, {}, set(), 0, 0
    for schema, channel, message in found:
        if schema is None or schema.encoding != "jsonschema" or channel.message_encoding != "json":
            fail(f"{channel.topic}: not JSON with a JSON Schema")
        if schema.id not in validators:
            validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
        value = json.loads(message.data)
        errors = list(validators[schema.id].iter_errors(value))
        if errors:
            fail(f"{channel.topic}: message {value} does not validate against {schema.name}: {errors[0].message}")
        topics.add(channel.topic)
        stream = channel.topic.rsplit("/", 1)[-1]
        if stream in SAMPLE_STREAMS:
            if abs(message.log_time - (start_ns + round(value["t_s"] * 1e9))) > 1000:
                fail(f"{channel.topic}: log time {message.log_time} is not started_at + t_s ({value['t_s']})")
            joined.setdefault(value["seq"], {}).update(value)
        elif stream == "events":
            events += 1
        elif stream == "camera":
            jpeg = base64.b64decode(value["data"], validate=True)
            if value["format"] != "jpeg" or not jpeg.startswith(b"\xff\xd8") or not jpeg.endswith(b"\xff\xd9"):
                fail(f"{channel.topic}: a frame that is not a JPEG ({value['format']}, {len(jpeg)} bytes)")
            frames += 1

    complete = {seq: v for seq, v in joined.items() if len(v) == 12}
    for seq, v in sorted(complete.items()):
        if seq not in csv_rows:
            fail(f"step {seq} is in the MCAP but not in the CSV")
        for column, x in csv_rows[seq].items():
            if v[column] != x:
                fail(f"step {seq}, {column}: MCAP {v[column]!r}, CSV {x!r}")
    if mode == "complete":
        if sorted(complete) != sorted(csv_rows):
            fail(f"the MCAP has {len(complete)} samples, the CSV {len(csv_rows)}")
        stored = [json.loads(m["json"]) for name, m in metadata if name == "fingerlab.manifest"]
        if not stored or stored[-1] != manifest:
            fail(f"the MCAP's last manifest {stored[-1] if stored else None} is not manifest.json {manifest}")
    else:
        steps = sorted(complete)
        if steps != list(range(len(steps))):
            fail("a cut MCAP holds a prefix of the run's steps")
    print(json.dumps({
        "mode": mode,
        "samples": len(complete),
        "csv_samples": len(csv_rows),
        "last_t_s": max((v["t_s"] for v in complete.values()), default=None),
        "events": events,
        "frames": frames,
        "topics": sorted(topics),
        "schemas_checked": len(validators),
    }))


if __name__ == "__main__":
    main()
