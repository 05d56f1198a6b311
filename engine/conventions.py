"""The glossary, stated once.

Shapes
    F  frames, J joints, K end sites.
    Arrays are frames-major: rotations (F, J, 4), positions (F, J, 3).

Quaternions
    Components are ordered (w, x, y, z), scalar first, unit length.
    They compose like rotation matrices: ``mul(a, b)`` applies ``b`` first,
    then ``a`` (a point p is rotated as ``a * b * p * conj(b) * conj(a)``).
    scipy's ``Rotation`` stores (x, y, z, w); ``quat.to_scipy`` and
    ``quat.from_scipy`` convert at the boundary.

Euler angles (BVH)
    A BVH rotation channel list such as ``Zrotation Xrotation Yrotation`` is
    the *intrinsic* order ``"ZXY"``: R = Rz(a) @ Rx(b) @ Ry(c), the same as
    ``Rotation.from_euler("ZXY", [a, b, c], degrees=True)``. Angles in files
    are degrees; inside the engine they are radians unless a name says ``_deg``.

Space
    Right-handed. The engine's canonical space is +Y up, +Z forward, and the
    character's left is +X; lengths in metres. Files keep their own units
    and axes until converted (``engine.retarget``).

Time
    ``frame_time`` in seconds; fps = 1 / frame_time.
"""

from __future__ import annotations

QUAT_ORDER = "wxyz"
UP = (0.0, 1.0, 0.0)
FORWARD = (0.0, 0.0, 1.0)
LEFT = (1.0, 0.0, 0.0)
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}

#: Units per metre for common mocap units.
INCH = 0.0254
CENTIMETRE = 0.01
#: The CMU skeleton unit used by cgspeed's BVH conversion (metres).
CMU_UNIT = 0.0254 / 0.45
