"""The samples, codes and flags of the contract, built from `contract.json`.

`contract.json` is what `executive contract --format json` prints (a test in the Rust
workspace fails when the copy here differs). Every sample becomes a `ctypes.Structure` with
the Rust field names, types and offsets and iceoryx2's payload type name; building one checks
its size and every offset against the JSON, so a layout this module got wrong is an error at
import, never a sample read with shifted fields.
"""

from __future__ import annotations

import ctypes
import enum
import json
from importlib import resources
from typing import Any, Dict, List, Type


class ContractError(Exception):
    """The contract file cannot be turned into samples (it names the sample and field)."""


_SCALARS: Dict[str, Any] = {
    "u8": ctypes.c_uint8,
    "u16": ctypes.c_uint16,
    "u32": ctypes.c_uint32,
    "u64": ctypes.c_uint64,
    "i8": ctypes.c_int8,
    "i16": ctypes.c_int16,
    "i32": ctypes.c_int32,
    "i64": ctypes.c_int64,
    "f32": ctypes.c_float,
    "f64": ctypes.c_double,
}


def ctype_of(ty: str) -> Any:
    """The ctypes type of a Rust field type: `u64`, `[f64; 7]`, `[[f64; 2]; 16]`."""
    ty = ty.strip()
    if ty.startswith("[") and ty.endswith("]"):
        inner, sep, count = ty[1:-1].rpartition(";")
        if not sep or not count.strip().isdigit():
            raise ContractError(f"field type `{ty}`: not `[T; N]`")
        return ctype_of(inner) * int(count)
    try:
        return _SCALARS[ty]
    except KeyError:
        raise ContractError(f"field type `{ty}`: not a type of the contract") from None


def _sample_class(spec: Dict[str, Any]) -> Type[ctypes.Structure]:
    type_name = spec["type_name"]
    name = type_name.split("::")[1]
    fields = [(f["name"], ctype_of(f["ty"])) for f in spec["fields"]]
    doc_lines = [f"`{spec['service']}` ({type_name}, {spec['size']} B): {spec['direction']}, {spec['rate']}.", ""]
    doc_lines += [f"{f['name']} ({f['ty']}): {f['meaning']}" for f in spec["fields"]]
    cls = type(
        name,
        (ctypes.Structure,),
        {
            "_fields_": fields,
            "__doc__": "\n".join(doc_lines),
            "type_name": staticmethod(lambda: type_name),
            "SERVICE": spec["service"],
            "LIMITS": dict(spec["limits"]),
            "__repr__": _repr,
        },
    )
    if ctypes.sizeof(cls) != spec["size"] or ctypes.alignment(cls) != spec["align"]:
        raise ContractError(
            f"{type_name}: size {ctypes.sizeof(cls)} align {ctypes.alignment(cls)} here, "
            f"{spec['size']} and {spec['align']} in the contract"
        )
    for f in spec["fields"]:
        at = getattr(cls, f["name"]).offset
        if at != f["offset"]:
            raise ContractError(f"{type_name}.{f['name']}: offset {at} here, {f['offset']} in the contract")
    return cls


def _repr(self: ctypes.Structure) -> str:
    parts = []
    for name, _ in self._fields_:
        v = getattr(self, name)
        if isinstance(v, ctypes.Array):
            v = list(v)
        parts.append(f"{name}={v!r}")
    return f"{type(self).__name__}({', '.join(parts)})"


def load(text: str | None = None) -> Dict[str, Any]:
    """The contract as data: the bundled `contract.json`, or the JSON text given."""
    if text is None:
        text = resources.files(__package__).joinpath("contract.json").read_text(encoding="utf-8")
    return json.loads(text)


SPEC = load()
CONTRACT_VERSION: int = SPEC["contract_version"]
#: Every joint array holds this many joints; an arm of n fills the first n.
JOINTS: int = SPEC["joints"]
#: θ-sized arrays: 12 parameters per joint.
PARAMETERS: int = SPEC["parameters"]
#: Every event service is notified with this id and no other.
EVENT_ID: int = SPEC["naming"]["event_id"]

SAMPLES: Dict[str, Type[ctypes.Structure]] = {}
for _s in SPEC["samples"]:
    _c = _sample_class(_s)
    SAMPLES[_c.__name__] = _c

JointState = SAMPLES["JointState"]
CameraFrame = SAMPLES["CameraFrame"]
PoseEstimate = SAMPLES["PoseEstimate"]
TorqueCommand = SAMPLES["TorqueCommand"]
ControllerTelemetry = SAMPLES["ControllerTelemetry"]
GroundTruth = SAMPLES["GroundTruth"]
RunControl = SAMPLES["RunControl"]
NodeStatus = SAMPLES["NodeStatus"]
Recorded = SAMPLES["Recorded"]


def _codes(name: str) -> List[Dict[str, Any]]:
    return SPEC["codes"][name]


Command = enum.IntEnum("Command", [(c["ident"], c["code"]) for c in _codes("Command")])
Command.__doc__ = "RunControl.command"
Role = enum.IntEnum("Role", [(c["ident"], c["code"]) for c in _codes("Role")])
Role.__doc__ = "NodeStatus.role"
NodeState = enum.IntEnum("NodeState", [(c["ident"], c["code"]) for c in _codes("NodeState")])
NodeState.__doc__ = "NodeStatus.state"
ControllerMode = enum.IntEnum("ControllerMode", [(c["ident"], c["code"]) for c in _codes("ControllerMode")])
ControllerMode.__doc__ = "TorqueCommand.mode and ControllerTelemetry.mode"
VisionState = enum.IntEnum("VisionState", [(c["ident"], c["code"]) for c in _codes("VisionState")])
VisionState.__doc__ = "PoseEstimate.vision"
Flags = enum.IntFlag("Flags", [(c["ident"], c["code"]) for c in _codes("JointState flags (bits)")])
Flags.__doc__ = "JointState.flags"
