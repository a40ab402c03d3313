"""vfx: Python handles on the vfx processes (iceoryx2 0.10, contract 6).

- `vfx.contract`: the samples (ctypes structures with iceoryx2's type names), codes and flags,
  built from the generated contract (`executive contract --format json`).
- `vfx.Plant`: the plant process from a controller's side (states in, torques out).
- `vfx.Controller`: the observer and controller from a plant's side (states and frames out,
  torques in).
- `vfx.naming`: the run's iceoryx2 prefix and root path; where the binaries are.
"""

from . import contract, naming
from .contract import (
    CONTRACT_VERSION,
    JOINTS,
    CameraFrame,
    Command,
    ControllerMode,
    Flags,
    JointState,
    NodeState,
    NodeStatus,
    PoseEstimate,
    Role,
    RunControl,
    TorqueCommand,
    VisionState,
)
from .handles import Controller, Plant, joint_state
from .ports import Gone

__all__ = [
    "CONTRACT_VERSION", "JOINTS", "CameraFrame", "Command", "ControllerMode", "Flags", "JointState",
    "NodeState", "NodeStatus", "PoseEstimate", "Role", "RunControl", "TorqueCommand", "VisionState", "Controller",
    "Plant", "Gone", "joint_state", "contract", "naming",
]
