#!/usr/bin/env python3
"""A Foxglove WebSocket client (protocol `foxglove.websocket.v1`, written against the
protocol's specification with the `websockets` package, not the executive's code): connects to
`executive run --live`, subscribes to the channels named, receives for a while, decodes every
message through its advertised ROS 2 schema with the MCAP project's ROS 2 decoder, and prints
as JSON: the server info, the advertised topics, and per subscribed topic the count, the rate
measured on this side, and the first and last decoded message's fields of interest.

Usage: scripts/live_client.py ws://HOST:PORT SECONDS TOPIC...
"""

import json
import struct
import sys
import time

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect


def fields(topic, m):
    if topic == "/joint_states":
        return {"names": list(m.name), "position": list(m.position)}
    if topic in ("/tf", "/tf_static"):
        return {"frames": [[t.header.frame_id, t.child_frame_id] for t in m.transforms]}
    if topic == "/robot_description":
        return {"starts": m.data[:40], "length": len(m.data)}
    if topic == "/camera/annotations":
        return {"point_sets": [len(p.points) for p in m.points]}
    return {}


def main(url, seconds, topics):
    out = {"topics": {}}
    with connect(url, subprotocols=["foxglove.websocket.v1"], open_timeout=10) as ws:
        out["subprotocol"] = ws.subprotocol
        info = json.loads(ws.recv(timeout=10))
        out["server_info"] = info
        adv = json.loads(ws.recv(timeout=10))
        assert adv["op"] == "advertise", adv
        channels = {c["id"]: c for c in adv["channels"]}
        out["advertised"] = sorted(c["topic"] for c in channels.values())
        decoders, subs = {}, []
        factory = DecoderFactory()
        for sub_id, (cid, c) in enumerate(
            (cid, c) for cid, c in channels.items() if c["topic"] in topics
        ):
            schema = Schema(id=cid + 1, name=c["schemaName"], encoding=c["schemaEncoding"],
                            data=c["schema"].encode())
            decoders[sub_id] = (c["topic"], factory.decoder_for(c["encoding"], schema))
            subs.append({"id": sub_id, "channelId": cid})
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except ConnectionClosed:
                # The run ended: what came is what there is.
                out["closed_by_server"] = True
                break
            if isinstance(frame, str):
                continue
            op, sub_id, stamp = struct.unpack_from("<BIQ", frame, 0)
            assert op == 1, op
            topic, decode = decoders[sub_id]
            m = decode(frame[13:])
            now = time.monotonic()
            t = out["topics"].setdefault(topic, {"count": 0, "first_at": now, "stamps_ns": []})
            t["count"] += 1
            t["last_at"] = now
            t["stamps_ns"].append(stamp)
            t.setdefault("first", fields(topic, m))
            t["last"] = fields(topic, m)
    for t in out["topics"].values():
        span = t.pop("last_at") - t.pop("first_at")
        stamps = t.pop("stamps_ns")
        t["rate_hz"] = (t["count"] - 1) / span if span > 0 else None
        # The rate by the messages' own stamps (the run's clock), free of this side's delays.
        if len(stamps) > 1 and stamps[-1] > stamps[0]:
            t["stamp_rate_hz"] = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)
        t["stamps_increase"] = all(b >= a for a, b in zip(stamps, stamps[1:]))
    print(json.dumps(out, indent=1, sort_keys=True))


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    main(sys.argv[1], float(sys.argv[2]), set(sys.argv[3:]))
