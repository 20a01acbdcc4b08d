"""One control step of an exported team with onnxruntime and NumPy only (no JAX).

    marladona export --checkpoint pretrained/3v3 --out policy.onnx
    python examples/onnx_policy.py policy.onnx

Blue (3 players, standing still) observes a hand-set 3v3 scene on the largest field; the observation is built
from the layout stored in the model's metadata (blue's team frame is the world frame).
"""
import json
import sys

import numpy as np
import onnxruntime as ort

session = ort.InferenceSession(sys.argv[1] if len(sys.argv) > 1 else "policy.onnx")
layout = json.loads(session.get_modelmeta().custom_metadata_map["marladona.observation_layout"])
norm, fields, h = layout["normalisation"], layout["fields"], layout["mates"]["history"]
hl, hw, ghw = fields["field_lengths"][-1] / 2, fields["field_width"] / 2, fields["goal_widths"][-1] / 2
blue = np.array([[-2.0, 0.0, 0.0], [-1.0, 0.8, 0.3], [-0.5, -0.6, -0.2]])  # x, y, yaw (m, rad)
red = np.array([[2.0, 0.1, np.pi], [1.0, -0.5, 3.0], [0.4, 0.7, -3.0]])
ball = np.array([0.0, 0.0])
count = min(len(blue), norm["count_cap"])
field_info = [ghw / hw, -ghw / hw, hl / norm["ref_half_length"], hw / norm["ref_half_width"], 1.0]

def pose_features(p):  # (x/hl, y/hw, sin, cos) repeated for every history step (the players stood still)
    return np.tile([p[0] / hl, p[1] / hw, np.sin(p[2]), np.cos(p[2])], h)

def neighbours(me, others):  # closest first
    order = np.argsort(np.hypot(*(others[:, :2] - me[:2]).T))
    return np.stack([pose_features(others[i]) for i in order])

local = np.array([[*pose_features(p)[:4], 0, 0, 0, ball[0] / hl, ball[1] / hw, 0, 0, *field_info, count, count]
                  for p in blue], np.float32)
mates = np.stack([neighbours(p, np.delete(blue, i, 0)) for i, p in enumerate(blue)]).astype(np.float32)
opps = np.stack([neighbours(p, red) for p in blue]).astype(np.float32)
feed = {"local": local, "mates": mates, "mates_mask": np.ones(mates.shape[:2], bool), "opps": opps,
        "opps_mask": np.ones(opps.shape[:2], bool)}
(action,) = session.run(["action"], feed)
for i, a in enumerate(action):
    print(f"blue_{i}: v=({a[0]:+.3f}, {a[1]:+.3f}) w={a[2]:+.3f} kick=({a[3]:+.3f}, {a[4]:+.3f})")
