#!/usr/bin/env python3
"""A joint-space PID controller for the plant, on the `vfx` package (pip install ./python).

It answers every JointState with a TorqueCommand of the same sequence number, driving the
joints to q0 + offset, and ends with the plant's final state. Either it starts the plant
itself (--scenario, through vfx.Plant.start) or it joins a plant started by hand with
`plant --autostart` (--run-id, through vfx.Plant.connect).

    python3 examples/python/pd_controller.py --scenario scenarios/ur5-eye-in-hand.toml \
        --mode lockstep --duration 3 --run-dir out --bin-dir target/release --arm ur5
    python3 examples/python/pd_controller.py --run-id ID

Exit code 0 when the final joint error is below the tolerance and the plant never entered its
safe stop (or, with --stop-at, when the run ended in the STOP this client sent).
"""

import argparse
import math
import sys
import time

import vfx

# Per-joint PID gains (N m/rad, N m s/rad, N m/(rad s)) for the arms of the scenarios.
GAINS = {
    "puma560": dict(
        kp=[2000.0, 4000.0, 2000.0, 150.0, 150.0, 100.0],
        kd=[150.0, 250.0, 100.0, 8.0, 8.0, 5.0],
        ki=[4000.0, 8000.0, 4000.0, 200.0, 200.0, 100.0],
    ),
    "ur5": dict(
        kp=[800.0, 1600.0, 800.0, 60.0, 60.0, 20.0],
        kd=[40.0, 80.0, 30.0, 2.0, 2.0, 0.5],
        ki=[1500.0, 3000.0, 1500.0, 100.0, 100.0, 30.0],
    ),
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", help="start the plant of this scenario (under --run-id if given)")
    ap.add_argument("--run-id", help="without --scenario: join the plant of this run, started by hand")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--duration", type=float, help="the plant's duration (s), with --scenario")
    ap.add_argument("--run-dir", help="where the plant writes its summary, with --scenario")
    ap.add_argument("--bin-dir", help="the folder of the plant binary (default $VFX_BIN_DIR or PATH)")
    ap.add_argument("--arm", choices=sorted(GAINS), default="puma560", help="whose gains")
    ap.add_argument("--offset-deg", type=float, default=5.0, help="goal offset of every joint")
    ap.add_argument("--tolerance-deg", type=float, default=0.5)
    ap.add_argument("--timeout-s", type=float, default=30.0, help="the longest wait for a state")
    ap.add_argument("--pause-at", type=int, default=-1, help="stall before answering this tick (tests the plant's lockstep wait)")
    ap.add_argument("--pause-s", type=float, default=0.0)
    ap.add_argument("--stop-at", type=int, default=-1, help="send STOP on vfx/run_control at this tick")
    ap.add_argument("--stop-after-send", action="store_true",
                    help="send that tick's torque first, then the STOP (default: the STOP first)")
    a = ap.parse_args()

    if a.scenario:
        plant = vfx.Plant.start(a.scenario, run_id=a.run_id, mode=a.mode, duration_s=a.duration, run_dir=a.run_dir, bin_dir=a.bin_dir)
    elif a.run_id:
        plant = vfx.Plant.connect(a.run_id, mode=a.mode)
    else:
        ap.error("give --scenario (start a plant) or --run-id (join one)")
    g = GAINS[a.arm]
    goal, integral, last_seq, safe_stop = None, None, None, False
    period = 1e-3
    with plant:
        for js in plant.states(timeout_s=a.timeout_s):
            n = js.n
            q, qd = js.q[:n], js.qd[:n]
            if goal is None:
                goal = [x + math.radians(a.offset_deg) for x in q]
                integral = [0.0] * n
            safe_stop |= bool(js.flags & vfx.Flags.SAFE_STOP)
            # In realtime the states skipped since the last are time the integral missed.
            dt = period * (1 if last_seq is None else max(js.seq - last_seq, 1))
            last_seq = js.seq
            tau = []
            for j in range(n):
                e = goal[j] - q[j]
                integral[j] += e * dt
                tau.append(g["kp"][j] * e - g["kd"][j] * qd[j] + g["ki"][j] * integral[j])
            if js.seq == a.pause_at:
                time.sleep(a.pause_s)
            if js.seq == a.stop_at and not a.stop_after_send:
                plant.stop()
            if plant.done:
                break
            plant.send(js.seq, tau)
            if js.seq == a.stop_at and a.stop_after_send:
                plant.stop()
        codes = plant.close()
    err = max(abs(goal[j] - js.q[j]) for j in range(js.n))
    print(
        f"pd_controller: run {plant.run_id}, final tick {js.seq}, max joint error {math.degrees(err):.4f} deg, "
        f"safe stop {safe_stop}, states skipped {plant.skipped}, plant exit {codes.get('plant')}"
    )
    if a.stop_at >= 0:
        return 0 if js.seq > a.stop_at and codes.get("plant", 0) == 0 else 1
    return 0 if math.degrees(err) < a.tolerance_deg and not safe_stop else 1


if __name__ == "__main__":
    sys.exit(main())
