#!/usr/bin/env python3
"""Golden data for the model crate from an independent implementation: Pinocchio (`pin` on PyPI).

`puma560`: builds the Puma 560 of shared/data/puma560.md programmatically (standard DH, the
published table as it stands, link 3 included, armature G^2 Jm, no friction).
`ur5`, `panda`: loads the URDF that PyPI's example-robot-data 6.0.0 ships (the same bytes as the
copy in robots/, which the Rust side reads), keeps the chain from the base link to the tip link
and locks every other joint at zero (the Panda's fingers), as the model's loader does.

Writes, at random states, the quantities `model/tests/golden_pinocchio.rs` compares against.

    pip install pin==4.1.0 example-robot-data==6.0.0 numpy
    python3 scripts/pinocchio_golden.py puma560 model/tests/data/puma560_pinocchio.json
    python3 scripts/pinocchio_golden.py ur5 model/tests/data/ur5_pinocchio.json
    python3 scripts/pinocchio_golden.py panda model/tests/data/panda_pinocchio.json
"""

import hashlib
import importlib.metadata
import json
import pathlib
import sys

import numpy as np
import pinocchio as pin

REPO = pathlib.Path(__file__).resolve().parent.parent

# robot: (copy in the repo, file in example-robot-data, base link, tip link, seed)
URDF_ROBOTS = {
    "ur5": ("robots/ur5_robot.urdf", "ur_description/urdf/ur5_robot.urdf", "base_link", "tool0", 5),
    "panda": ("robots/panda.urdf", "panda_description/urdf/panda.urdf", "panda_link0", "panda_link8", 7),
}

N_STATES = 64
SEED = 560

# d, a, alpha, m, r (com in DH frame j), diag(I about com), Jm, G
TABLE = [
    (0.67183, 0.0, np.pi / 2, 0.0, (0, 0, 0), (0, 0.35, 0), 200e-6, -62.6111),
    (0.0, 0.4318, 0.0, 17.4, (-0.3638, 0.006, 0.2275), (0.13, 0.524, 0.539), 200e-6, 107.815),
    (0.15005, 0.0203, -np.pi / 2, 4.8, (-0.0203, -0.0141, 0.070), (0.066, 0.086, 0.0125), 200e-6, -53.7063),
    (0.4318, 0.0, np.pi / 2, 0.82, (0, 0.019, 0), (1.8e-3, 1.3e-3, 1.8e-3), 33e-6, 76.0364),
    (0.0, 0.0, -np.pi / 2, 0.34, (0, 0, 0), (0.3e-3, 0.4e-3, 0.3e-3), 33e-6, 71.923),
    (0.0, 0.0, 0.0, 0.09, (0, 0, 0.032), (0.15e-3, 0.15e-3, 0.04e-3), 33e-6, 76.686),
]


def dh_constant(d, a, alpha):
    """Tz(d) Tx(a) Rx(alpha)."""
    c, s = np.cos(alpha), np.sin(alpha)
    rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return pin.SE3(rot, np.array([a, 0.0, d]))


def build():
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0, 0, -9.81]), np.zeros(3))
    parent = 0
    placement = pin.SE3.Identity()
    armature = []
    for j, (d, a, alpha, m, r, i_diag, jm, gear) in enumerate(TABLE):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{j + 1}")
        body = dh_constant(d, a, alpha)
        inertia = pin.Inertia(m, np.array(r, dtype=float), np.diag(np.array(i_diag, dtype=float)))
        model.appendBodyToJoint(jid, inertia, body)
        armature.append(gear * gear * jm)
        parent, placement = jid, body
    model.armature = np.array(armature)
    flange = model.addFrame(pin.Frame("flange", parent, placement, pin.FrameType.OP_FRAME))
    return model, flange


def build_urdf(robot):
    """The chain of `robot` from its packaged URDF, every joint off the chain locked at zero."""
    committed, packaged, base, tip, _ = URDF_ROBOTS[robot]
    dist = importlib.metadata.distribution("example-robot-data")
    assert dist.version == "6.0.0", f"example-robot-data {dist.version}, 6.0.0 is pinned"
    path = pathlib.Path(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{packaged}"))
    digest = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()
    assert digest(path) == digest(REPO / committed), f"{committed} is not example-robot-data's {packaged}"
    full = pin.buildModelFromUrdf(str(path))
    on_chain = set()
    j = full.frames[full.getFrameId(tip)].parentJoint
    while j != 0:
        on_chain.add(j)
        j = full.parents[j]
    locked = [j for j in range(1, full.njoints) if j not in on_chain]
    model = pin.buildReducedModel(full, locked, pin.neutral(full))
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    base_pose = data.oMf[model.getFrameId(base)]
    assert np.allclose(base_pose.homogeneous, np.eye(4), atol=0), f"{base} is not the world frame"
    return model, model.getFrameId(tip), committed, base, tip


def theta(model):
    """Per joint: Pinocchio's 10 dynamic parameters (inertia about the joint frame's origin),
    armature, viscous friction (0 here)."""
    out = []
    for j in range(1, model.njoints):
        out += list(model.inertias[j].toDynamicParameters())
        out += [float(model.armature[j - 1]), 0.0]
    return out


def main(robot, path):
    if robot == "puma560":
        model, flange = build()
        seed, extra = SEED, {}
    else:
        model, flange, urdf, base, tip = build_urdf(robot)
        seed = URDF_ROBOTS[robot][4]
        extra = {
            "urdf": urdf, "base": base, "tip": tip,
            "joint_names": [model.names[j] for j in range(1, model.njoints)],
            "link_mass": [float(model.inertias[j].mass) for j in range(1, model.njoints)],
            "lower": model.lowerPositionLimit.tolist(), "upper": model.upperPositionLimit.tolist(),
            "effort": model.effortLimit.tolist(), "velocity": model.velocityLimit.tolist(),
            "damping": model.damping.tolist(), "friction": model.friction.tolist(),
        }
    n = model.nv
    data = model.createData()
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(N_STATES):
        q = rng.uniform(-np.pi, np.pi, n)
        dq, ddq = rng.normal(0, 1.5, n), rng.normal(0, 3.0, n)
        dq_r, ddq_r = rng.normal(0, 1.5, n), rng.normal(0, 3.0, n)

        tau = pin.rnea(model, data, q, dq, ddq).copy()
        mass = pin.crba(model, data, q).copy()
        mass = np.triu(mass) + np.triu(mass, 1).T
        cor = pin.computeCoriolisMatrix(model, data, q, dq).copy()
        grav = pin.computeGeneralizedGravity(model, data, q).copy()

        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        jb = pin.getFrameJacobian(model, data, flange, pin.LOCAL).copy()
        t_flange = data.oMf[flange].homogeneous.copy()
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        pin.updateFramePlacements(model, data)
        djb = pin.getFrameJacobianTimeVariation(model, data, flange, pin.LOCAL).copy()

        y_theta = mass @ ddq_r + cor @ dq_r + grav

        # Self-checks of the reference itself, so a misused Pinocchio call cannot slip through.
        assert np.allclose(tau, mass @ ddq + cor @ dq + grav, atol=1e-9), "rnea vs M, C, g"
        yr = lambda v, a: pin.computeJointTorqueRegressor(model, data, q, v, a).copy()
        th = np.array(theta(model)).reshape(n, 12)
        th_rb = th[:, :10].reshape(-1)
        y_sl = yr((dq + dq_r) / 2, ddq_r) - yr((dq - dq_r) / 2, 0 * ddq_r) + yr(0 * dq, 0 * ddq_r)
        assert np.allclose(y_sl @ th_rb + model.armature * ddq_r, y_theta, atol=1e-9), "regressor"
        h = 1e-6
        jp = lambda qq: (pin.computeJointJacobians(model, data, qq), pin.updateFramePlacements(model, data),
                         pin.getFrameJacobian(model, data, flange, pin.LOCAL).copy())[2]
        djb_fd = (jp(q + h * dq) - jp(q - h * dq)) / (2 * h)
        assert np.allclose(djb, djb_fd, atol=1e-6), "dJb vs finite differences of Jb"

        states.append({
            "q": q.tolist(), "dq": dq.tolist(), "ddq": ddq.tolist(),
            "dq_r": dq_r.tolist(), "ddq_r": ddq_r.tolist(),
            "tau": tau.tolist(), "M": mass.tolist(), "C": cor.tolist(),
            "Jb": jb.tolist(), "dJb": djb.tolist(), "g": grav.tolist(),
            "Y_theta": y_theta.tolist(), "T_flange": t_flange.tolist(),
        })
    out = {
        "generator": "scripts/pinocchio_golden.py",
        "pinocchio_version": pin.__version__,
        "robot": robot,
        "seed": seed,
        "theta": theta(model),
        **extra,
        "states": states,
    }
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print(f"wrote {len(states)} states to {path} (pinocchio {pin.__version__})")


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("puma560", *URDF_ROBOTS):
        sys.exit(f"usage: {sys.argv[0]} puma560|{'|'.join(URDF_ROBOTS)} OUT.json")
    main(sys.argv[1], sys.argv[2])
