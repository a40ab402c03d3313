#!/usr/bin/env python3
"""Checks the run log's standard channels (`/joint_states`, `/tf`, `/tf_static`,
`/robot_description`) with the MCAP project's own Python reader and ROS 2 decoder and the
standard library's XML parser, independently of the executive's code, and prints what it found
as JSON:

- `joint_states`: count, the names, how many positions are not the recorded
  `/vfx/joint_state` q of the same tick to the bit;
- `tf`: count; whether the frames form one tree rooted at `world` (every child has one
  parent); the largest difference between the camera pose composed along the tree
  (world → base_link → link1 … link6 → flange → camera) and the recorded ground truth's camera
  pose of the same tick (metres, and the Frobenius norm of the rotations' difference); and
  in the last one, how far `target_estimate` is from `target` in the world (metres);
- `urdf`: the document from `/robot_description` equals the `robot.urdf` attachment; its
  revolute joints (in chain order) and links; the largest difference between the camera pose
  from the URDF's own chain (its joint origins and the recorded q) and the ground truth;
- `camera`: counts of `/camera/calibration` and `/camera/annotations` (one each per recorded
  `/vfx/camera_frame`), the calibration's size and K, how many annotations' measured points
  are not the recorded frame's visible features to the bit, and the mean distance (px) between
  the estimate's projection and the measured points in the last frame; the images' count,
  whether each is a PNG (chunk CRCs, zlib) of the calibration's size, and whether each
  image's stamp is its frame's annotations' stamp;
- the counts of the recorded `/vfx/joint_state` and `/vfx/ground_truth`.

Usage: scripts/check_viewer_channels.py RUN_DIR/run.mcap
"""

import json
import math
import struct
import sys
import xml.etree.ElementTree as ET
import zlib

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def matvec(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def compose(g, h):
    """(R, p) ∘ (R', p') = (R R', R p' + p)."""
    (r1, p1), (r2, p2) = g, h
    return matmul(r1, r2), [a + b for a, b in zip(matvec(r1, p2), p1)]


def quat_to_matrix(x, y, z, w):
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]


def rpy_to_matrix(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    rz = [[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]
    ry = [[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]
    rx = [[1, 0, 0], [0, cr, -sr], [0, sr, cr]]
    return matmul(rz, matmul(ry, rx))


def rot_z(a):
    return [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]


def tf_pose(t):
    tr, q = t.transform.translation, t.transform.rotation
    return quat_to_matrix(q.x, q.y, q.z, q.w), [tr.x, tr.y, tr.z]


def difference(g, r_true, p_true):
    r, p = g
    dp = math.sqrt(sum((a - b) ** 2 for a, b in zip(p, p_true)))
    dr = math.sqrt(sum((r[i][j] - r_true[i][j]) ** 2 for i in range(3) for j in range(3)))
    return dp, dr


def to_world(parent, frame):
    """The pose of `frame` in `world`, composed along the tree (`parent`: child → (its
    parent, its pose in the parent))."""
    path, f = [], frame
    while f != "world":
        path.append(parent[f][1])
        f = parent[f][0]
    g = ([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0, 0, 0])
    for h in reversed(path):
        g = compose(g, h)
    return g


def bits(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def png_size(data):
    """(width, height) of a PNG whose chunks' CRCs hold and whose image data inflates to one
    filter byte and `width` bytes per row; None otherwise."""
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    i, chunks = 8, []
    while i < len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        kind, body = data[i + 4:i + 8], data[i + 8:i + 8 + n]
        (crc,) = struct.unpack(">I", data[i + 8 + n:i + 12 + n])
        if zlib.crc32(kind + body) != crc:
            return None
        chunks.append((kind, body))
        i += 12 + n
    w, h, depth, color = struct.unpack(">IIBB", chunks[0][1][:10])
    raw = zlib.decompress(b"".join(b for k, b in chunks if k == b"IDAT"))
    if depth != 8 or color != 0 or len(raw) != h * (w + 1):
        return None
    return w, h


def urdf_chain(doc):
    """The joints from base_link to camera, in order: (name, type, (R, p) of the origin)."""
    root = ET.fromstring(doc)
    by_parent = {}
    for j in root.findall("joint"):
        by_parent[j.find("parent").get("link")] = j
    chain, link = [], "base_link"
    while link in by_parent:
        j = by_parent[link]
        o = j.find("origin")
        xyz = [float(x) for x in o.get("xyz").split()]
        rpy = [float(x) for x in o.get("rpy").split()]
        chain.append((j.get("name"), j.get("type"), (rpy_to_matrix(*rpy), xyz)))
        link = j.find("child").get("link")
    links = [l.get("name") for l in root.findall("link")]
    return chain, links, link


def main(path):
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        attachments = {a.name: a.data.decode() for a in reader.iter_attachments()}
        q_by_tick, truth, statics, described = {}, {}, [], []
        js_names, js_count, js_wrong = None, 0, 0
        tf_msgs = []
        counts = {"/vfx/joint_state": 0, "/vfx/ground_truth": 0, "/vfx/camera_frame": 0}
        frames, calibrations, annotations, images = {}, [], [], []
        for schema, channel, message, d in reader.iter_decoded_messages(log_time_order=False):
            t = channel.topic
            if t == "/vfx/joint_state":
                counts[t] += 1
                q_by_tick[d.seq] = list(d.q)[:d.n]  # the arm's n joints
            elif t == "/vfx/ground_truth":
                counts[t] += 1
                truth[d.seq] = ([list(d.r_wc[0:3]), list(d.r_wc[3:6]), list(d.r_wc[6:9])],
                                list(d.p_wc))
            elif t == "/joint_states":
                js_count += 1
                js_names = list(d.name)
                js_wrong_here = (message.sequence, list(d.position))
                tf_msgs.append(("js", js_wrong_here))
            elif t == "/tf":
                tf_msgs.append(("tf", (message.sequence, d.transforms)))
            elif t == "/tf_static":
                statics.append(d.transforms)
            elif t == "/robot_description":
                described.append(d.data)
            elif t == "/vfx/camera_frame":
                counts[t] += 1
                frames[d.seq] = [
                    [d.features[2 * k], d.features[2 * k + 1]]
                    for k in range(d.n)
                    if d.visibility[k] == 0
                ]
            elif t == "/camera/calibration":
                calibrations.append((d.width, d.height, list(d.k)))
            elif t == "/camera/annotations":
                annotations.append((message.sequence, d))
            elif t == "/camera/image":
                images.append((message.sequence, d.header.stamp, d.format, bytes(d.data)))
    # Joint states against the recorded ones, to the bit.
    for kind, (seq, payload) in tf_msgs:
        if kind == "js":
            q = q_by_tick.get(seq)
            if q is None or [bits(x) for x in q] != [bits(x) for x in payload]:
                js_wrong += 1
    out["joint_states"] = {"count": js_count, "names": js_names, "not_the_recorded_q": js_wrong}
    # The tree: the static transforms (the same in every file) and each /tf.
    static = {}
    for msg in statics:
        for t in msg:
            static[t.child_frame_id] = (t.header.frame_id, tf_pose(t))
    tf_count, max_dp, max_dr, one_tree, compared = 0, 0.0, 0.0, True, 0
    dynamic = set()
    estimate_error = None
    for kind, (seq, transforms) in tf_msgs:
        if kind != "tf":
            continue
        tf_count += 1
        parent = dict(static)
        for t in transforms:
            dynamic.add(t.child_frame_id)
            if t.child_frame_id in parent:
                one_tree = False
            parent[t.child_frame_id] = (t.header.frame_id, tf_pose(t))
        # Every frame reaches world, without a cycle.
        for frame in parent:
            seen, f = set(), frame
            while f != "world":
                if f in seen or f not in parent:
                    one_tree = False
                    break
                seen.add(f)
                f = parent[f][0]
        if "target_estimate" in parent and "target" in parent:
            # The estimate composed into the world against the true target (the last tf's).
            est, true = to_world(parent, "target_estimate"), to_world(parent, "target")
            estimate_error = difference(est, true[0], true[1])[0]
        if seq in truth and "camera" in parent:
            dp, dr = difference(to_world(parent, "camera"), *truth[seq])
            max_dp, max_dr, compared = max(max_dp, dp), max(max_dr, dr), compared + 1
    out["tf"] = {
        "count": tf_count,
        "static_frames": sorted(static),
        "frames": sorted(dynamic),
        "one_tree_rooted_at_world": one_tree,
        "compared_with_ground_truth": compared,
        "camera_position_error_m": max_dp,
        "camera_rotation_error": max_dr,
        "last_estimate_position_error_m": estimate_error,
    }
    # The URDF: its own chain with the recorded q gives the true camera pose.
    doc = described[0] if described else None
    u = {"described": len(described), "same_as_attachment": doc == attachments.get("robot.urdf")}
    if doc is not None:
        chain, links, tip = urdf_chain(doc)
        revolute = [n for n, kind, _ in chain if kind == "revolute"]
        u.update({"revolute_joints": revolute, "links": links, "tip": tip})
        max_dp, max_dr, compared = 0.0, 0.0, 0
        for seq, q in q_by_tick.items():
            if seq not in truth:
                continue
            g = ([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0, 0, 0])
            k = 0
            for _, kind, origin in chain:
                g = compose(g, origin)
                if kind == "revolute":
                    g = compose(g, (rot_z(q[k]), [0, 0, 0]))
                    k += 1
            dp, dr = difference(g, *truth[seq])
            max_dp, max_dr, compared = max(max_dp, dp), max(max_dr, dr), compared + 1
        u.update({"compared_with_ground_truth": compared, "camera_position_error_m": max_dp,
                  "camera_rotation_error": max_dr})
    out["urdf"] = u
    cam = {"calibrations": len(calibrations), "annotations": len(annotations)}
    if calibrations:
        cam["width"], cam["height"], cam["k"] = calibrations[0]
    wrong, last_error = 0, None
    for seq, d in annotations:
        measured = [[p.x, p.y] for p in d.points[0].points]
        want = frames.get(seq)
        if want is None or [[bits(x) for x in p] for p in measured] != [
            [bits(x) for x in p] for p in want
        ]:
            wrong += 1
        projected = [[p.x, p.y] for p in d.points[1].points]
        if projected and len(projected) == len(measured):
            last_error = sum(
                math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(projected, measured)
            ) / len(measured)
    cam["measured_not_the_recorded_features"] = wrong
    cam["images"] = len(images)
    size = (cam.get("width"), cam.get("height"))
    cam["images_not_png_of_the_camera"] = sum(
        1 for _, _, fmt, data in images if fmt != "png" or png_size(data) != size
    )
    stamp = {seq: (a.points[0].timestamp.sec, a.points[0].timestamp.nanosec) for seq, a in annotations}
    cam["images_not_stamped_as_their_annotations"] = sum(
        1 for seq, st, _, _ in images if stamp.get(seq) != (st.sec, st.nanosec)
    )
    cam["last_mean_projection_error_px"] = last_error
    out["camera"] = cam
    out["recorded"] = counts
    print(json.dumps(out, indent=1, sort_keys=True))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
