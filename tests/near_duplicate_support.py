"""Motion whose frames come close to one another, as real archives have it: a Mixamo walk in a
circle whose laps repeat (written here, so no third-party file is needed)."""

from __future__ import annotations

import numpy as np


def mixamo_circle_walk(path, fps: float = 60.0, seconds: float = 20.0, period: float = 1.0, steps_per_lap: int = 8):
    """Write a BVH of a walk in a circle on a Mixamo rig (`mixamorig:` names, centimetres,
    T-pose rest, ZXY channels, angles in -180..180 as Mixamo writes them) at `fps`: one gait
    cycle every `period` seconds at 1.2 m/s, a lap every `steps_per_lap` cycles, so each lap's
    frames are the same numbers as the last lap's. Returns path."""
    joints: list[tuple[str, str | None, tuple, tuple | None]] = [("Hips", None, (0, 0, 0), None)]

    def j(name, parent, off, end=None):
        joints.append((name, parent, off, end))

    j("Spine", "Hips", (0, 10, 0))
    j("Spine1", "Spine", (0, 12, 0))
    j("Spine2", "Spine1", (0, 13, 0))
    j("Neck", "Spine2", (0, 15, 0))
    j("Head", "Neck", (0, 10, 0), (0, 18, 0))
    for side, sx in (("Left", 1), ("Right", -1)):
        j(f"{side}Shoulder", "Spine2", (sx * 8, 10, 0))
        j(f"{side}Arm", f"{side}Shoulder", (sx * 12, 0, 0))
        j(f"{side}ForeArm", f"{side}Arm", (sx * 27, 0, 0))
        j(f"{side}Hand", f"{side}ForeArm", (sx * 25, 0, 0), (sx * 10, 0, 0))
    for side, sx in (("Left", 1), ("Right", -1)):
        j(f"{side}UpLeg", "Hips", (sx * 9, -7, 0))
        j(f"{side}Leg", f"{side}UpLeg", (0, -42, 0))
        j(f"{side}Foot", f"{side}Leg", (0, -40, 0))
        j(f"{side}ToeBase", f"{side}Foot", (0, -7, 13), (0, 0, 8))
    children: dict = {}
    for n, p, _, _ in joints:
        children.setdefault(p, []).append(n)
    info = {n: (o, e) for n, _, o, e in joints}
    order: list[str] = []
    lines = ["HIERARCHY"]

    def emit(n, depth):
        o, e = info[n]
        pad = "\t" * depth
        lines.append(f"{pad}{'ROOT' if depth == 0 else 'JOINT'} mixamorig:{n}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
        if depth == 0:
            lines.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        else:
            lines.append(f"{pad}\tCHANNELS 3 Zrotation Xrotation Yrotation")
        order.append(n)
        for c in children.get(n, []):
            emit(c, depth + 1)
        if e is not None:
            lines.extend(
                [f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}", f"{pad}\t}}"]
            )
        lines.append(f"{pad}}}")

    emit("Hips", 0)
    F = int(round(seconds * fps))
    t = np.arange(F) / fps
    ph = 2 * np.pi * t / period
    speed = 120.0  # cm/s
    radius = steps_per_lap * speed * period / (2 * np.pi)
    th = speed / radius * t
    vals = {n: np.zeros((F, 3)) for n in order}  # Z, X, Y rotation, degrees
    pos = np.stack((radius * np.sin(th), 100 + 2 * np.cos(2 * ph), radius * np.cos(th)), axis=1)
    vals["Hips"][:, 2] = (np.degrees(th) + 270.0) % 360.0 - 180.0  # facing along the circle
    vals["Hips"][:, 0] = 3 * np.sin(ph)
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        p = ph if s > 0 else ph + np.pi
        vals[f"{side}UpLeg"][:, 1] = -25 * np.sin(p)
        vals[f"{side}Leg"][:, 1] = 35 * np.maximum(0, np.sin(p + 1.2))
        vals[f"{side}Foot"][:, 1] = 10 * np.sin(p)
        vals[f"{side}Arm"][:, 0] = -s * 75
        vals[f"{side}Arm"][:, 2] = 15 * np.sin(p + np.pi)
        vals[f"{side}ForeArm"][:, 2] = s * 10
    table = np.concatenate([pos] + [vals[n] for n in order], axis=1)
    lines += ["MOTION", f"Frames: {F}", f"Frame Time: {1.0 / fps:.7f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in table]
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")
    return path
