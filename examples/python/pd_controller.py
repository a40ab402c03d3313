#!/usr/bin/env python3
"""A joint-space PID controller for the plant, written against the topics alone.

It proves the hardware-in-the-loop contract from outside the Rust code: iceoryx2 0.10 from
PyPI, ctypes mirrors of the samples, the run's own prefix and root path. It answers every
JointState with a TorqueCommand of the same sequence number, driving the joints to
q0 + offset, and exits when the plant publishes its final state.

    python3 examples/python/pd_controller.py --run-id ID [--offset-deg 5] [--tolerance-deg 0.5]

Exit code 0 when the final joint error is below the tolerance and the plant never entered its
safe stop.
"""

import argparse
import ctypes
import math
import os
import sys
import stat
import time

import iceoryx2 as iox2

import vfx_samples as vfx

KP = [2000.0, 4000.0, 2000.0, 150.0, 150.0, 100.0]  # N m/rad
KD = [150.0, 250.0, 100.0, 8.0, 8.0, 5.0]  # N m s/rad
KI = [4000.0, 8000.0, 4000.0, 200.0, 200.0, 100.0]  # N m/(rad s)


def base_dir() -> str:
    """Where this user's runs keep their iceoryx2 root (the executive's RunId::base_dir):
    $XDG_RUNTIME_DIR/vfx when that directory is a real directory of ours that nobody else may
    write and the path is at most 24 bytes, otherwise /tmp/vfx_<euid>."""
    xdg = os.environ.get("XDG_RUNTIME_DIR", "")
    if xdg.startswith("/") and len(os.path.join(xdg, "vfx")) <= 24:
        try:
            st = os.lstat(xdg)
            if stat.S_ISDIR(st.st_mode) and st.st_uid == os.geteuid() and st.st_mode & 0o022 == 0:
                return os.path.join(xdg, "vfx")
        except OSError:
            pass
    return f"/tmp/vfx_{os.geteuid()}"


def config(run_id: str) -> "iox2.config.Config":
    c = iox2.config.default()
    c.global_cfg.prefix = iox2.FileName.new(f"vfx{os.geteuid()}_{run_id}_")
    c.global_cfg.root_path = iox2.Path.new(f"{base_dir()}/{run_id}/")
    return c


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-id", required=True, help="the run's identity, as given to the plant")
    ap.add_argument("--offset-deg", type=float, default=5.0, help="goal offset of every joint")
    ap.add_argument("--tolerance-deg", type=float, default=0.5)
    ap.add_argument("--timeout-s", type=float, default=60.0)
    ap.add_argument("--pause-at", type=int, default=-1, help="stall before answering this tick (tests the plant's lockstep wait)")
    ap.add_argument("--pause-s", type=float, default=0.0)
    a = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    node = iox2.NodeBuilder.new().config(config(a.run_id)).create(iox2.ServiceType.Ipc)
    js_service = node.service_builder(iox2.ServiceName.new(vfx.JOINT_STATE)).publish_subscribe(vfx.JointState).open_or_create()
    js_event = node.service_builder(iox2.ServiceName.new(vfx.JOINT_STATE)).event().open_or_create()
    tc_service = node.service_builder(iox2.ServiceName.new(vfx.TORQUE_COMMAND)).publish_subscribe(vfx.TorqueCommand).open_or_create()
    tc_event = node.service_builder(iox2.ServiceName.new(vfx.TORQUE_COMMAND)).event().open_or_create()
    sub = js_service.subscriber_builder().buffer_size(4).create()
    listener = js_event.listener_builder().create()
    pub = tc_service.publisher_builder().create()
    notifier = tc_event.notifier_builder().create()

    goal = None
    integral = [0.0] * 6
    last = None
    safe_stop = False
    sent = 0
    deadline = time.monotonic() + a.timeout_s
    period = 1e-3
    while time.monotonic() < deadline:
        listener.timed_wait(iox2.Duration.from_millis(100))
        while True:
            sample = sub.receive()
            if sample is None:
                break
            js = sample.payload().contents
            q = list(js.q)
            qd = list(js.qd)
            seq = js.seq
            flags = js.flags
            n = js.n  # the arm's joints (the gains below are the Puma's six)
            sample.delete()
            if goal is None:
                goal = [x + math.radians(a.offset_deg) for x in q]
            safe_stop |= bool(flags & vfx.SAFE_STOP)
            tau = []
            for j in range(n):
                e = goal[j] - q[j]
                integral[j] += e * period
                tau.append(KP[j] * e - KD[j] * qd[j] + KI[j] * integral[j])
            if seq == a.pause_at:
                time.sleep(a.pause_s)
            out = pub.loan_uninit()
            cmd = vfx.TorqueCommand(seq=seq, publish_ns=time.monotonic_ns(), mode=0, n=n, sample=sent)
            sent += 1
            for j in range(n):
                cmd.tau[j] = tau[j]
            out = out.write_payload(cmd)
            out.send()
            notifier.notify()
            last = (seq, q, flags)
            if flags & vfx.FINAL:
                err = max(abs(goal[j] - q[j]) for j in range(n))
                print(f"pd_controller: final tick {seq}, max joint error {math.degrees(err):.4f} deg, safe stop {safe_stop}")
                return 0 if math.degrees(err) < a.tolerance_deg and not safe_stop else 1
    print(f"pd_controller: timed out; last state {last}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
