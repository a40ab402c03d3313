#!/usr/bin/env python3
"""Golden data for the model crate from an independent implementation: Pinocchio (`pin` on PyPI).

Builds the Puma 560 of shared/data/puma560.md programmatically (standard DH, the published table
as it stands, link 3 included, armature G^2 Jm, no friction) and writes, at random states, the
quantities `model/tests/rnea_golden.rs` compares against.

    pip install pin==4.1.0 numpy
    python3 scripts/pinocchio_golden.py model/tests/data/puma560_pinocchio.json
"""

import json
import sys

import numpy as np
import pinocchio as pin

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


def theta(model):
    """Per joint: Pinocchio's 10 dynamic parameters (inertia about the joint frame's origin),
    armature, viscous friction (0 here)."""
    out = []
    for j in range(1, model.njoints):
        out += list(model.inertias[j].toDynamicParameters())
        out += [float(model.armature[j - 1]), 0.0]
    return out


def main(path):
    model, flange = build()
    data = model.createData()
    rng = np.random.default_rng(SEED)
    states = []
    for _ in range(N_STATES):
        q = rng.uniform(-np.pi, np.pi, 6)
        dq, ddq = rng.normal(0, 1.5, 6), rng.normal(0, 3.0, 6)
        dq_r, ddq_r = rng.normal(0, 1.5, 6), rng.normal(0, 3.0, 6)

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
        th = np.array(theta(model)).reshape(6, 12)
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
        "seed": SEED,
        "theta": theta(model),
        "states": states,
    }
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print(f"wrote {len(states)} states to {path} (pinocchio {pin.__version__})")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "model/tests/data/puma560_pinocchio.json")
