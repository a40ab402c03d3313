#!/usr/bin/env python3
"""A plant written in Python against the Rust observer and controller (vfx.Controller): it
plays a recorded lockstep run back to them and compares their answers with the recording.

The recording is read with the MCAP project's reader (pip install mcap): each message is the
4-byte CDR header and then the sample's bytes, which `vfx.contract`'s structures read. Every
recorded camera frame is published before the first joint state published after it (the
plant publishes a tick's frame just before its state); every joint state is published in
order, and the torque and the estimate that answer it are compared with the recorded ones,
bit for bit. The whole log is read into memory first (fine for a test's seconds; the
executive's own `executive replay` streams an hour's).

    python3 examples/python/replay_plant.py RUN_DIR [--scenario FILE] [--bin-dir target/release] [--out DIR]

Exit 0: every torque and estimate identical; 1: they differ (the first difference printed);
2: the replay could not run.
"""

import argparse
import ctypes
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader

import vfx

TOPICS = {f"/{t.SERVICE}": t for t in (vfx.JointState, vfx.CameraFrame, vfx.TorqueCommand, vfx.PoseEstimate)}


def log_files(run_dir: Path):
    """run.mcap and its continuations run.1.mcap, run.2.mcap, ..."""
    files = [run_dir / "run.mcap"]
    while (p := run_dir / f"run.{len(files)}.mcap").exists():
        files.append(p)
    return [f for f in files if f.exists()]


def read(run_dir: Path):
    """(states by tick, frames in order, torques by tick, estimates by tick)."""
    states, frames, torques, estimates = {}, [], {}, {}
    for f in log_files(run_dir):
        with open(f, "rb") as fh:
            for _, channel, message in make_reader(fh).iter_messages():
                t = TOPICS.get(channel.topic)
                if t is None:
                    continue
                body = message.data[4:]
                if len(body) != ctypes.sizeof(t):
                    raise ValueError(f"{f}: a {channel.topic} message of {len(body)} B, the contract's is {ctypes.sizeof(t)}")
                x = t.from_buffer_copy(body)
                if t is vfx.JointState:
                    states[x.seq] = x
                elif t is vfx.CameraFrame:
                    frames.append(x)
                elif t is vfx.TorqueCommand:
                    torques[x.seq] = x
                else:
                    estimates[x.seq] = x
    frames.sort(key=lambda fr: fr.publish_ns)
    return states, frames, torques, estimates


def same(a, b, fields):
    """Whether the named fields of two samples are the same bytes."""
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, ctypes.Array):
            x, y = bytes(x), bytes(y)
        if x != y:
            return name
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--bin-dir", help="the folder of the observer and controller binaries")
    ap.add_argument("--scenario", type=Path, help="the scenario the observer and controller load (default the run's own: RUN_DIR/scenario.toml)")
    ap.add_argument("--out", type=Path, help="where the replayed processes write their summaries (default RUN_DIR/pyreplay)")
    a = ap.parse_args()
    if not log_files(a.run_dir):
        print(f"replay_plant: {a.run_dir}: no run.mcap", file=sys.stderr)
        return 2
    states, frames, torques, estimates = read(a.run_dir)
    if not states or min(states) != 0:
        print(f"replay_plant: {a.run_dir}: no joint state of tick 0 recorded", file=sys.stderr)
        return 2
    out = a.out or a.run_dir / "pyreplay"
    compared, first = 0, None
    fi = 0
    with vfx.Controller.start(a.scenario or a.run_dir / "scenario.toml", mode="lockstep", run_dir=out, bin_dir=a.bin_dir,
                              stdout=subprocess.DEVNULL) as ctl:
        for k in range(len(states)):
            js = states.get(k)
            if js is None:
                print(f"replay_plant: tick {k}: no joint state recorded", file=sys.stderr)
                return 2
            recorded_ns = js.publish_ns
            while fi < len(frames) and frames[fi].publish_ns <= recorded_ns:
                ctl.publish_frame(frames[fi])
                fi += 1
            ctl.publish_state(js)
            if js.flags & vfx.Flags.FINAL:
                break
            tc, pe = ctl.torque(k), ctl.estimate(k)
            if k in torques and k in estimates:
                compared += 1
                d = same(torques[k], tc, ["tau", "mode", "n"]) or same(estimates[k], pe, ["p", "r", "u_e", "frame_seq"])
                if d and first is None:
                    first = (k, d)
    print(f"replay_plant: {compared} ticks compared, frames published {fi} of {len(frames)}, "
          + ("identical" if first is None else f"first difference at tick {first[0]} in {first[1]}"))
    return 0 if first is None and compared > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
