"""Handles on the run's processes: `Plant` for a controller written in Python, `Controller`
for a plant (a robot driver, a simulator) written in Python.

Both start the Rust processes (or connect to ones started elsewhere), open the topics in the
order the contract needs, and stop and clean up on `close()` (or at the end of a `with`).
"""

from __future__ import annotations

import gc
import json
import math
import os
import subprocess
import time
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence

from . import contract as c
from . import naming
from .ports import Gone, Publisher, Subscriber, node

_MODES = ("lockstep", "realtime")


def _check_mode(mode: str) -> str:
    if mode not in _MODES:
        raise ValueError(f"mode `{mode}` must be one of {', '.join(_MODES)}")
    return mode


class _Run:
    """What both handles share: the run's id, this client's node, the processes it started,
    run control, and the orderly end."""

    def __init__(self, run_id: str, mode: str, bin_dir: Optional[os.PathLike], run_dir: Optional[os.PathLike]):
        self.run_id = naming.check_run_id(run_id)
        self.mode = _check_mode(mode)
        self.bin_dir = bin_dir
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.processes: Dict[str, subprocess.Popen] = {}
        self._ports: List = []
        self._control: Optional[Publisher] = None
        self._node = None
        self._closed = False

    def _spawn(self, role: str, scenario: os.PathLike, duration_s: Optional[float],
               lockstep_wait_s: Optional[float], extra: Sequence[str], stdout, stderr) -> None:
        args = [str(naming.find_binary(role, self.bin_dir)), "--scenario", str(scenario),
                "--run-id", self.run_id, "--mode", self.mode]
        if self.run_dir is not None:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            args += ["--run-dir", str(self.run_dir)]
        if duration_s is not None:
            args += ["--duration", repr(float(duration_s))]
        if lockstep_wait_s is not None:
            args += ["--lockstep-wait-s", repr(float(lockstep_wait_s))]
        args += list(extra)
        self.processes[role] = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=stdout, stderr=stderr)

    def _check_alive(self) -> None:
        for role, p in self.processes.items():
            code = p.poll()
            if code is not None and code != 0:
                raise Gone(f"the {role} exited with status {code}")

    def _deadline(self, timeout_s: float) -> float:
        return time.monotonic() + timeout_s

    def _open_node(self, name: str) -> None:
        self._node = node(self.run_id, name)

    def send_command(self, command: "c.Command", start_ns: int = 0) -> None:
        """Publishes a RunControl on `vfx/run_control` (STOP, START, RESUME)."""
        if self._control is None:
            self._control = Publisher(self._node, c.RunControl, self._deadline(10.0))
        self._control.publish(c.RunControl(seq=self._control.sent + 1, command=int(command), start_ns=start_ns))

    def stop(self) -> None:
        """STOP on `vfx/run_control`: the plant holds the robot in its safe stop for the
        scenario's `stop_hold_ms`, publishes its final state and exits; so do the others."""
        self.send_command(c.Command.STOP)

    def wait(self, timeout_s: float = 30.0) -> Dict[str, int]:
        """Waits for every process this handle started to exit; their exit codes by role.
        A process still running after `timeout_s` is killed (its code is then negative)."""
        deadline = self._deadline(timeout_s)
        codes = {}
        for role, p in self.processes.items():
            try:
                codes[role] = p.wait(max(deadline - time.monotonic(), 0.0))
            except subprocess.TimeoutExpired:
                p.kill()
                codes[role] = p.wait()
        return codes

    def summary(self, role: str) -> dict:
        """The process's own summary (`<run_dir>/<role>.json`, written when it exits)."""
        if self.run_dir is None:
            raise ValueError("summary(): the handle was started without run_dir")
        return json.loads((self.run_dir / f"{role}.json").read_text())

    def close(self, clean: bool = True) -> Dict[str, int]:
        """Ends the run: STOP if a process this handle started still runs, reaps them, drops
        this client's ports and node, and (`clean`) removes the run's iceoryx2 files with
        `executive clean --run-id` when this handle started the processes."""
        if self._closed:
            return {}
        self._closed = True
        codes: Dict[str, int] = {}
        try:
            if any(p.poll() is None for p in self.processes.values()) and self._node is not None:
                try:
                    self.stop()
                except Exception:
                    pass
            codes = self.wait()
        finally:
            for port in self._ports + ([self._control] if self._control else []):
                port.close()
            self._ports.clear()
            self._control = None
            self._node = None
            # iceoryx2's objects go when the last reference does: before the files do.
            gc.collect()
            if clean and self.processes:
                exe = naming.find_binary("executive", self.bin_dir)
                subprocess.run([str(exe), "clean", "--run-id", self.run_id], check=False,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return codes

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Plant(_Run):
    """The plant, from a controller's side: joint states in, torques out.

        with Plant.start("scenarios/ur5-eye-in-hand.toml", mode="lockstep", duration_s=2) as plant:
            for js in plant.states():
                plant.send(js.seq, my_law(js.q[:js.n], js.qd[:js.n]))

    In lockstep every state comes in order and the plant waits for each torque (up to
    `lockstep_wait_s`); in realtime `states()` gives the newest state (the older ones waiting
    are counted in `skipped`) and a torque late for its deadline is held by the plant.
    """

    @classmethod
    def start(cls, scenario: os.PathLike, *, run_id: Optional[str] = None, mode: str = "lockstep",
              duration_s: Optional[float] = None, run_dir: Optional[os.PathLike] = None,
              bin_dir: Optional[os.PathLike] = None, lockstep_wait_s: Optional[float] = None,
              extra_args: Sequence[str] = (), stdout=None, stderr=None, timeout_s: float = 20.0) -> "Plant":
        """Starts the plant binary for `scenario` with `--autostart` (it starts its clock
        200 ms after this client's torque publisher appears) and connects to it."""
        self = cls(run_id or naming.fresh_run_id(), mode, bin_dir, run_dir)
        self._spawn("plant", scenario, duration_s, lockstep_wait_s, ["--autostart", *extra_args], stdout, stderr)
        try:
            self._connect(timeout_s)
        except BaseException:
            self.close()
            raise
        return self

    @classmethod
    def connect(cls, run_id: str, *, mode: str = "lockstep", timeout_s: float = 20.0) -> "Plant":
        """Connects to the plant of run `run_id`, started elsewhere (`plant --autostart`)."""
        self = cls(run_id, mode, None, None)
        self._connect(timeout_s)
        return self

    def _connect(self, timeout_s: float) -> None:
        deadline = self._deadline(timeout_s)
        self._open_node("pyplantclient")
        # The state subscriber first: the plant starts once it sees the torque publisher.
        self._states = Subscriber(self._node, c.JointState, deadline, buffer=4)
        self._torques = Publisher(self._node, c.TorqueCommand, deadline)
        self._ports += [self._states, self._torques]
        self.skipped = 0
        self.n: Optional[int] = None
        self.done = False

    def next_state(self, timeout_s: float = 30.0) -> "c.JointState":
        """The next joint state: in lockstep the oldest not yet taken, in realtime the newest.
        Gone if none comes within `timeout_s` or a process of this handle died."""
        deadline = self._deadline(timeout_s)
        while True:
            if self.mode == "lockstep":
                js = self._states.receive()
            else:
                waiting = self._states.drain()
                self.skipped += max(len(waiting) - 1, 0)
                js = waiting[-1] if waiting else None
            if js is not None:
                self.n = js.n
                self.done = bool(js.flags & c.Flags.FINAL)
                return js
            self._check_alive()
            left = deadline - time.monotonic()
            if left <= 0:
                raise Gone(f"run {self.run_id}: no joint state within {timeout_s} s")
            self._states.wait(min(left, 0.1))

    def states(self, timeout_s: float = 30.0) -> Iterator["c.JointState"]:
        """Every joint state (lockstep) or the newest each time (realtime), up to and with
        the final one (flag FINAL)."""
        while not self.done:
            yield self.next_state(timeout_s)

    def send(self, seq: int, tau: Sequence[float], mode: "c.ControllerMode" = c.ControllerMode.TRACK) -> None:
        """The torque (N m) answering state `seq`, one per joint of the arm."""
        n = len(tau)
        if not 1 <= n <= c.JOINTS:
            raise ValueError(f"tau: {n} torques; the contract carries 1 to {c.JOINTS}")
        if self.n is not None and n != self.n:
            raise ValueError(f"tau: {n} torques for an arm of {self.n} joints")
        cmd = c.TorqueCommand(seq=seq, mode=int(mode), n=n)
        for j, t in enumerate(tau):
            cmd.tau[j] = float(t)
        self._torques.publish(cmd)


class Controller(_Run):
    """The observer and the controller, from a plant's side: joint states and camera frames
    out, torques in. For a robot driver or a simulator written in Python.

        with Controller.start("scenarios/ur5-eye-in-hand.toml") as ctl:
            ctl.publish_frame(frame)          # when the camera has one
            ctl.publish_state(js)             # every tick
            tau = ctl.torque(js.seq).tau      # lockstep: wait for the answer
    """

    @classmethod
    def start(cls, scenario: os.PathLike, *, run_id: Optional[str] = None, mode: str = "lockstep",
              run_dir: Optional[os.PathLike] = None, bin_dir: Optional[os.PathLike] = None,
              lockstep_wait_s: Optional[float] = None, stdout=None, stderr=None,
              timeout_s: float = 20.0) -> "Controller":
        """Starts the observer and the controller for `scenario`, waits until both are
        ready, and starts them (START on `vfx/run_control`: this client is the clock)."""
        self = cls(run_id or naming.fresh_run_id(), mode, bin_dir, run_dir)
        for role in ("observer", "controller"):
            self._spawn(role, scenario, None, lockstep_wait_s if role == "controller" else None, (), stdout, stderr)
        try:
            self._connect(timeout_s, start=True)
        except BaseException:
            self.close()
            raise
        return self

    @classmethod
    def connect(cls, run_id: str, *, mode: str = "lockstep", start: bool = True,
                timeout_s: float = 20.0) -> "Controller":
        """Connects to the observer and controller of run `run_id`, started elsewhere, and
        (`start`) sends START once both are ready."""
        self = cls(run_id, mode, None, None)
        self._connect(timeout_s, start=start)
        return self

    def _connect(self, timeout_s: float, start: bool) -> None:
        deadline = self._deadline(timeout_s)
        self._open_node("pycontrollerclient")
        status = Subscriber(self._node, c.NodeStatus, deadline, buffer=16)
        self._ports.append(status)
        ready = set()
        while ready != {c.Role.OBSERVER, c.Role.CONTROLLER}:
            self._check_alive()
            for st in status.drain():
                if st.contract_version != c.CONTRACT_VERSION:
                    raise Gone(f"a process of run {self.run_id} speaks contract {st.contract_version}, this package {c.CONTRACT_VERSION}")
                if st.state == c.NodeState.READY and st.role in (c.Role.OBSERVER, c.Role.CONTROLLER):
                    ready.add(c.Role(st.role))
                if st.state == c.NodeState.FAILED:
                    raise Gone(f"the {c.Role(st.role).name.lower()} of run {self.run_id} failed")
            if time.monotonic() > deadline:
                raise Gone(f"run {self.run_id}: observer and controller not ready in {timeout_s} s (ready: {sorted(r.name for r in ready)})")
            status.wait(0.05)
        self._status = status
        self._states = Publisher(self._node, c.JointState, deadline)
        self._frames = Publisher(self._node, c.CameraFrame, deadline)
        self._torques = Subscriber(self._node, c.TorqueCommand, deadline, buffer=16)
        self._estimates = Subscriber(self._node, c.PoseEstimate, deadline, buffer=16)
        self._ports += [self._states, self._frames, self._torques, self._estimates]
        self._pending: Dict[int, "c.TorqueCommand"] = {}
        self._pending_estimates: Dict[int, "c.PoseEstimate"] = {}
        if start:
            # The processes' subscribers were there before these publishers: connected.
            self.send_command(c.Command.START, time.monotonic_ns())

    def publish_state(self, js: "c.JointState") -> None:
        """Publishes a joint state (tick `seq`; `n` joints; FINAL on the last)."""
        if not 1 <= js.n <= c.JOINTS:
            raise ValueError(f"JointState.n = {js.n}: must be 1 to {c.JOINTS}")
        self._states.publish(js)

    def publish_frame(self, frame: "c.CameraFrame") -> None:
        """Publishes a camera frame (publish it before the state of the tick it is due at)."""
        self._frames.publish(frame)

    def torque(self, seq: int, timeout_s: float = 10.0) -> "c.TorqueCommand":
        """The torque answering state `seq` (lockstep: the controller answers every state).
        Gone after `timeout_s` without it."""
        return self._answer(self._torques, self._pending, seq, timeout_s, "torque")

    def estimate(self, seq: int, timeout_s: float = 10.0) -> "c.PoseEstimate":
        """The observer's estimate for tick `seq`."""
        return self._answer(self._estimates, self._pending_estimates, seq, timeout_s, "estimate")

    def newest_torque(self) -> Optional["c.TorqueCommand"]:
        """Realtime: the newest torque received (None if none waits)."""
        waiting = self._torques.drain()
        return waiting[-1] if waiting else None

    def _answer(self, sub: Subscriber, pending: dict, seq: int, timeout_s: float, what: str):
        deadline = self._deadline(timeout_s)
        while seq not in pending:
            for x in sub.drain():
                if x.seq >= seq:
                    pending[x.seq] = x
            if seq in pending:
                break
            self._check_alive()
            left = deadline - time.monotonic()
            if left <= 0:
                raise Gone(f"run {self.run_id}: no {what} for tick {seq} within {timeout_s} s")
            sub.wait(min(left, 0.1))
        for k in [k for k in pending if k < seq]:
            del pending[k]
        return pending.pop(seq)


def joint_state(seq: int, q: Sequence[float], qd: Sequence[float], *, t_ns: Optional[int] = None,
                applied: Sequence[float] = (), flags: int = 0, period_ns: int = 1_000_000) -> "c.JointState":
    """A JointState for an arm of len(q) joints (t_ns = seq × period_ns unless given)."""
    n = len(q)
    if not 1 <= n <= c.JOINTS or len(qd) != n or len(applied) not in (0, n):
        raise ValueError(f"joint_state: q, qd (and applied) must have the same 1 to {c.JOINTS} entries")
    if not all(math.isfinite(x) for x in (*q, *qd, *applied)):
        raise ValueError("joint_state: q, qd and applied must be finite")
    js = c.JointState(seq=seq, t_ns=seq * period_ns if t_ns is None else t_ns, flags=int(flags), n=n)
    for j in range(n):
        js.q[j], js.qd[j] = q[j], qd[j]
        if applied:
            js.applied[j] = applied[j]
    return js
