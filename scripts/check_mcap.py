#!/usr/bin/env python3
"""Reads a run log (run.mcap) with the MCAP project's own Python reader and ROS 2 decoder
(pip install mcap mcap-ros2-support), independently of the executive's code, and prints what
it found as JSON: per recorded topic (`/vfx/...`) the schema, the message count, whether
every message decoded, the first and last sequence number, the last message's fields, non-finite floats, how many
messages carry each bit of a `flags` field, and two layout checks — the decoded `seq`
must equal the record's sequence field and the decoded `publish_ns` must stand at one fixed
offset from the record's publish time, for every message. The channels derived for viewers
(`/joint_states`, `/tf`, ...) are counted under `derived`.

A file cut short (the executive killed outright) is reported as `complete: false` with what a
streaming read recovers up to its last whole record (`streamed`, messages per topic); anything
else that does not parse is an error (exit 1).

Usage: scripts/check_mcap.py [--states] RUN_DIR/run.mcap

--states adds `joint_states`: every joint state as [seq, the IEEE-754 bits of q[n] and qd[n],
flags].
"""

import json
import math
import struct
import sys

from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory


def floats(msg):
    """Every float field of a decoded message, arrays flattened."""
    for name in msg.__slots__:
        v = getattr(msg, name)
        if isinstance(v, float):
            yield name, v
        elif isinstance(v, (list, tuple)):
            for x in v:
                if isinstance(x, float):
                    yield name, x


def plain(v):
    """A decoded field as JSON can carry it (strict JSON has no NaN: those become strings)."""
    if isinstance(v, (bytes, bytearray, list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return v


def main(path, with_states=False):
    # With --states: every joint state's seq and the bits of its q and qd, to compare with the
    # trajectory.
    states = [] if with_states else None
    out = {"file": path, "channels": {}}
    # 1. A streaming pass over every record: the file parses from magic to magic (and CRCs).
    kinds, topics, streamed = {}, {}, {}
    out["complete"] = True
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                k = type(record).__name__
                kinds[k] = kinds.get(k, 0) + 1
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    t = topics.get(record.channel_id, "?")
                    streamed[t] = streamed.get(t, 0) + 1
        except EndOfFile:
            # Cut short, but at a record boundary: everything before it is readable.
            out["complete"] = False
    out["records"] = kinds
    out["streamed"] = streamed
    if not out["complete"]:
        print(json.dumps(out, indent=1, sort_keys=True, allow_nan=False))
        return
    # 2. The indexed reader: summary, footer, and every message decoded through its schema.
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        out["profile"] = header.profile
        out["library"] = header.library
        summary = reader.get_summary()
        out["summary"] = summary is not None
        out["statistics_messages"] = (
            summary.statistics.message_count if summary and summary.statistics else None
        )
        out["attachments"] = [a.name for a in reader.iter_attachments()]
        out["metadata"] = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for schema, channel, message, decoded in reader.iter_decoded_messages(
            log_time_order=False
        ):
            if not channel.topic.startswith("/vfx/"):
                # The standard channels derived for viewers (scripts/check_viewer_channels.py
                # checks their contents): counted, and they decode.
                d = out.setdefault("derived", {}).setdefault(
                    channel.topic, {"schema": schema.name, "count": 0}
                )
                d["count"] += 1
                # The last message's numeric fields (as /controller/theta_distance's).
                d["last"] = {
                    n: plain(getattr(decoded, n))
                    for n in decoded.__slots__
                    if isinstance(getattr(decoded, n), (int, float))
                }
                continue
            c = out["channels"].setdefault(
                channel.topic,
                {
                    "schema": schema.name,
                    "schema_encoding": schema.encoding,
                    "message_encoding": channel.message_encoding,
                    "count": 0,
                    "first_seq": None,
                    "last_seq": None,
                    "seq_mismatch": 0,
                    "publish_offsets": set(),
                    "nonfinite": {},
                    "flag_counts": {},
                },
            )
            c["count"] += 1
            if c["first_seq"] is None:
                c["first_seq"] = decoded.seq
            c["last_seq"] = decoded.seq
            if decoded.seq % (1 << 32) != message.sequence:
                c["seq_mismatch"] += 1
            c["publish_offsets"].add(message.publish_time - decoded.publish_ns)
            c["last"] = {n: plain(getattr(decoded, n)) for n in decoded.__slots__}
            if states is not None and channel.topic == "/vfx/joint_state":
                # As the doubles' bit patterns: exact whatever parses the JSON.
                # The arm's n joints (the arrays hold the largest arm's).
                n = decoded.n
                values = list(decoded.q)[:n] + list(decoded.qd)[:n]
                bits = [struct.unpack("<Q", struct.pack("<d", x))[0] for x in values]
                states.append([decoded.seq] + bits + [decoded.flags])
            # How many messages carry each bit of a `flags` field.
            for bit in range(32):
                if getattr(decoded, "flags", 0) & (1 << bit):
                    k = str(1 << bit)
                    c["flag_counts"][k] = c["flag_counts"].get(k, 0) + 1
            for name, x in floats(decoded):
                if not math.isfinite(x):
                    c["nonfinite"][name] = c["nonfinite"].get(name, 0) + 1
    for c in out["channels"].values():
        offs = c.pop("publish_offsets")
        # One clock offset for the whole file, up to rounding of the realtime clock read.
        c["publish_offset_spread_ns"] = max(offs) - min(offs) if offs else 0
    if states is not None:
        out["joint_states"] = states
    print(json.dumps(out, indent=1, sort_keys=True, allow_nan=False))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--states"]
    if len(args) != 1:
        sys.exit(__doc__)
    main(args[0], with_states="--states" in sys.argv[1:])
