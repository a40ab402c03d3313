"""ctypes mirrors of the executive's sample contract (executive/src/contract.rs).

Every structure has the same fields, sizes and alignment as the Rust `#[repr(C)]` sample
and the same iceoryx2 type name, so iceoryx2 0.10 connects it to the Rust processes. A change
of layout bumps the contract version and the names on both sides. Every data sample ends with
`sample`, the publisher's own sample number from 0: the run log finds lost samples by its gaps,
so a client that publishes numbers its samples too.
"""

import ctypes

MAX_FEATURES = 16
# Every joint array holds the largest arm's joints; an arm of n fills the first n.
JOINTS = 7


class JointState(ctypes.Structure):
    """Plant -> everyone, every tick: q (rad), qd (rad/s), the applied torque (N m), the first
    `n` entries of each the arm's."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("publish_ns", ctypes.c_uint64),
        ("t_ns", ctypes.c_uint64),
        ("q", ctypes.c_double * JOINTS),
        ("qd", ctypes.c_double * JOINTS),
        ("applied", ctypes.c_double * JOINTS),
        ("flags", ctypes.c_uint32),
        ("n", ctypes.c_uint32),
        ("sample", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "vfx::JointState::v4"


class TorqueCommand(ctypes.Structure):
    """Controller -> plant, every tick: the torque (N m) answering JointState `seq`; `n` must be
    the arm's number of joints (the plant refuses a command for another)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("publish_ns", ctypes.c_uint64),
        ("tau", ctypes.c_double * JOINTS),
        ("mode", ctypes.c_uint32),
        ("n", ctypes.c_uint32),
        ("sample", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "vfx::TorqueCommand::v4"


class CameraFrame(ctypes.Structure):
    """Plant -> observer, at the camera rate: pixel coordinates of the target's points."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("publish_ns", ctypes.c_uint64),
        ("capture_tick", ctypes.c_uint64),
        ("capture_ns", ctypes.c_uint64),
        ("n", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
        ("visibility", ctypes.c_uint8 * MAX_FEATURES),
        ("features", (ctypes.c_double * 2) * MAX_FEATURES),
        ("sample", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "vfx::CameraFrame::v4"


class RunControl(ctypes.Structure):
    """Executive -> nodes on `vfx/run_control` (history 1: a node that joins late gets the last
    command). `command`: START, STOP or RESUME below; for START, `start_ns` is the
    CLOCK_MONOTONIC time of tick 0."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("publish_ns", ctypes.c_uint64),
        ("command", ctypes.c_uint32),
        ("_reserved", ctypes.c_uint32),
        ("start_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "vfx::RunControl::v4"


class NodeStatus(ctypes.Structure):
    """Nodes -> executive on `vfx/node_status`, at least every 100 ms (the heartbeat): `role`
    and `state` are the codes below, `tick` the last tick processed, `misses` the node's own
    deadline misses, `contract_version` CONTRACT_VERSION (the executive refuses another)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("publish_ns", ctypes.c_uint64),
        ("role", ctypes.c_uint32),
        ("state", ctypes.c_uint32),
        ("tick", ctypes.c_uint64),
        ("misses", ctypes.c_uint64),
        ("pid", ctypes.c_uint32),
        ("contract_version", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "vfx::NodeStatus::v4"


CONTRACT_VERSION = 4

# RunControl.command
START = 1
STOP = 2
RESUME = 3

# NodeStatus.role
PLANT = 1
OBSERVER = 2
CONTROLLER = 3

# NodeStatus.state
READY = 1
RUNNING = 2
DONE = 3
FAILED = 4

# JointState.flags
SAFE_STOP = 1 << 0
TORQUE_SATURATED = 1 << 1
JOINT_LIMIT = 1 << 2
TORQUE_REJECTED = 1 << 3
TORQUE_MISSED = 1 << 4
FINAL = 1 << 5
INTEGRATION_FAILED = 1 << 6

# Service names (each data service has an event service of the same name).
JOINT_STATE = "vfx/joint_state"
CAMERA_FRAME = "vfx/camera_frame"
TORQUE_COMMAND = "vfx/torque_command"
RUN_CONTROL = "vfx/run_control"
NODE_STATUS = "vfx/node_status"

assert ctypes.sizeof(JointState) == 208
assert ctypes.sizeof(TorqueCommand) == 88
assert ctypes.sizeof(CameraFrame) == 320
assert ctypes.sizeof(RunControl) == 32
assert ctypes.sizeof(NodeStatus) == 48
