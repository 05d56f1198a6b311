"""Reading our glTF files back without our writer's help, and the Khronos glTF-Validator.

`decode(path)` reads a .glb/.gltf with pygltflib and plain numpy: the joints' rest
translations, the keyed root translation and joint rotations, the inverse bind matrices and
the mesh, and poses the skeleton by its own forward kinematics (4x4 matrices, not ours).
`validate(paths)` runs the validator (npm `gltf-validator`, installed by
`scripts/setup.sh test` into tests/node/node_modules) under Node on each file.
"""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

NODE_DIR = ROOT / "tests" / "node"
NODE = shutil.which("node")
NO_VALIDATOR = "needs Node and the glTF-Validator: scripts/setup.sh test (npm ci in tests/node)"
HAS_VALIDATOR = NODE is not None and (NODE_DIR / "node_modules" / "gltf-validator" / "package.json").is_file()

DTYPES = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}
WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def validate(paths) -> dict[str, dict]:
    """{path: the validator's report} for every file, in one Node run."""
    if not HAS_VALIDATOR:
        pytest.skip(NO_VALIDATOR)
    proc = subprocess.run(
        [NODE, str(NODE_DIR / "validate.mjs"), *map(str, paths)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def issues(report: dict) -> tuple[int, int, list]:
    i = report["issues"]
    return i["numErrors"], i["numWarnings"], i["messages"]


@dataclass
class Decoded:
    names: list[str]
    parents: np.ndarray  # (J,)
    rest: np.ndarray  # (J, 3) node translations
    times: np.ndarray  # (F,)
    rotations: np.ndarray  # (F, J, 4) x, y, z, w
    translations: dict[int, np.ndarray]  # node -> (F, 3)
    ibm: np.ndarray  # (J, 4, 4)
    primitives: list[dict]  # POSITION, NORMAL, JOINTS_0, WEIGHTS_0, indices
    interpolations: set

    def matrices(self, frame: int) -> np.ndarray:
        """(J, 4, 4) world matrices of the joints at `frame`."""
        from scipy.spatial.transform import Rotation

        J = len(self.names)
        world = np.zeros((J, 4, 4))
        for j in range(J):
            local = np.eye(4)
            local[:3, :3] = Rotation.from_quat(self.rotations[frame, j]).as_matrix()
            local[:3, 3] = self.translations[j][frame] if j in self.translations else self.rest[j]
            p = self.parents[j]
            world[j] = local if p < 0 else world[p] @ local
        return world

    def positions(self, frame: int) -> np.ndarray:
        return self.matrices(frame)[:, :3, 3]


def decode(path: Path) -> Decoded:
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    if blob is None:
        uri = g.buffers[0].uri
        blob = base64.b64decode(uri.split(",", 1)[1])

    def read(index: int) -> np.ndarray:
        a = g.accessors[index]
        v = g.bufferViews[a.bufferView]
        n = WIDTH[a.type]
        data = np.frombuffer(blob, DTYPES[a.componentType], a.count * n, (v.byteOffset or 0) + (a.byteOffset or 0))
        return data.reshape(a.count, n) if n > 1 else data

    skin = g.skins[0]
    joints = list(skin.joints)
    index = {node: j for j, node in enumerate(joints)}
    parents = np.full(len(joints), -1)
    for node, j in index.items():
        for c in g.nodes[node].children or []:
            parents[index[c]] = j
    anim = g.animations[0]
    F = g.accessors[anim.samplers[0].input].count
    rotations = np.tile([0.0, 0.0, 0.0, 1.0], (F, len(joints), 1))
    translations = {}
    interpolations = set()
    times = None
    for ch in anim.channels:
        s = anim.samplers[ch.sampler]
        interpolations.add(s.interpolation)
        times = read(s.input)
        values = read(s.output).astype(float)
        if ch.target.path == "rotation":
            rotations[:, index[ch.target.node]] = values
        elif ch.target.path == "translation":
            translations[index[ch.target.node]] = values
    prims = []
    for mesh in g.meshes:
        for p in mesh.primitives:
            at = p.attributes
            prims.append(
                {
                    "POSITION": read(at.POSITION).astype(float),
                    "NORMAL": read(at.NORMAL).astype(float),
                    "JOINTS_0": read(at.JOINTS_0).astype(int),
                    "WEIGHTS_0": read(at.WEIGHTS_0).astype(float),
                    "indices": read(p.indices).astype(int).reshape(-1, 3),
                }
            )
    return Decoded(
        names=[g.nodes[n].name for n in joints],
        parents=parents,
        rest=np.array([g.nodes[n].translation or [0, 0, 0] for n in joints], float),
        times=np.asarray(times, float),
        rotations=rotations,
        translations=translations,
        ibm=read(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1).astype(float),
        primitives=prims,
        interpolations=interpolations,
    )


# ---------------------------------------------------------------- the files under test

MIXAMO = "bvhpython_tests/test_freebvh.bvh"  # a Mixamo export (mixamorig: names, cm)
AMC = "cmu_asf_amc/01_01.amc"  # CMU's ASF/AMC, inches, 120 fps


def avatar(*args, env=None) -> subprocess.CompletedProcess:
    """`python -m avatar ARGS` in the checkout (test_cli_errors.avatar)."""
    from test_cli_errors import avatar as run

    return run(*args, cwd=ROOT, env=env)


def make_outputs(folder: Path) -> dict:
    """Each must-show file and, from the same command, the BVH it is compared with:
    {key: {"gltf": path, "bvh": path, "command": [...]} or {"skipped": why}}. JSON in, JSON out
    (for test_blender_export.once_per_session)."""
    from conftest import SAMPLE_ARCHIVE, corpus_file

    import engine
    from engine.graph import create_database, save_database

    clips = [
        (p.stem, engine.load_bvh(p).slice(1, None)) for p in sorted((SAMPLE_ARCHIVE / "walk").glob("walk_0[25]_01.bvh"))
    ]
    db = folder / "walk.avdb"
    save_database(create_database(clips), db)
    try:
        rig = str(corpus_file(MIXAMO))
    except pytest.skip.Exception as exc:
        rig = None
        why = str(exc)
    commands = {
        "synth": ["synth", db, "--frames", "240", "--seed", "4", "-o", "{out}"],
        "convert": ["convert", corpus_file(AMC), "{out}", "--fps", "30"],
        "onto mixamo": ["synth", db, "--frames", "240", "--seed", "5", "--onto", rig, "-o", "{out}"] if rig else None,
    }
    result: dict = {}
    for key, cmd in commands.items():
        if cmd is None:
            result[key] = {"skipped": why}
            continue
        entry: dict = {"command": [str(c) for c in cmd]}
        for suffix in (".glb", ".bvh"):
            out = folder / f"{key.replace(' ', '_')}{suffix}"
            r = avatar(*[str(out) if c == "{out}" else c for c in cmd])
            assert r.returncode == 0, r.stderr
            entry[suffix[1:] if suffix == ".bvh" else "gltf"] = str(out)
            entry.setdefault("said", []).append(r.stdout.strip())
        result[key] = entry
    return result


def reference_positions(entry: dict):
    """(positions (F, J, 3) in glTF's metres and axes, the skeleton's size in metres, names) of
    the BVH an output is compared with: for a rig, scaled and turned as the writer does."""
    import engine
    from engine.retarget.maximal import convert

    motion = engine.load_bvh(entry["bvh"])
    scale, A = 1.0, np.eye(3)
    if "--onto" in entry["command"]:  # as engine.retarget.rig.onto reports the rig
        report = convert(engine.load_bvh(entry["command"][entry["command"].index("--onto") + 1]))[1]
        scale, A = report.scale, np.array(report.axes)
    return scale * motion.positions() @ A.T, scale * motion.size, list(motion.names), motion.frame_time
