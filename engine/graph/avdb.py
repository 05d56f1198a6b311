""".avdb files: the safe on-disk format of a motion database (engine.graph.database).

A zip of .npy arrays plus a JSON metadata member (``meta.npy``, UTF-8 bytes) carrying the
format version, the settings, and a SHA-256 of every array. Written with numpy (members
stored, not compressed), read by our own strict reader that trusts nothing in the file:

- the zip: at most the known members, no encryption, stored or deflated only; every declared
  size is checked against the file and the limits *before* anything is inflated, and a deflated
  member is inflated in bounded steps that stop at its declared size;
- each .npy header is matched exactly (the form numpy writes: dtype, C order, shape) and the
  declared shape must account for the member's bytes exactly; no pickle, ever;
- the metadata: a size limit, a nesting-depth limit checked before parsing, no NaN/Infinity,
  and it must be byte-for-byte the canonical JSON this module writes, so whitespace padding or
  any edit the checksum would not see is refused; then the checksum over it and over every array;
- every value: finite, in range (unit quaternions, weights and distances >= 0, indices inside
  the arrays they index, positions within MAX_METRES).

Arrays are read-only views of the file's bytes: read into memory for files up to MAP_BYTES,
memory-mapped (not copied) for larger ones. A mapped database must not be rewritten in place
while it is open (avatar itself always writes a new file and renames it). Anything wrong raises DatabaseError
with the file and a reason; nothing in a file is ever executed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import mmap
import os
import re
import struct
import typing
import zipfile
import zlib

import numpy as np

from engine import limits
from engine.labels import category

from .database import FORMAT, VERSION, Database, DatabaseError, Settings

# ---- files ------------------------------------------------------------------------------------
_ARRAYS = {  # name -> (dtype, ndim)
    "parents": ("int64", 1),
    "offsets": ("float64", 2),
    "end_parents": ("int64", 1),
    "end_offsets": ("float64", 2),
    "clip_ranges": ("int64", 2),
    "starts": ("int64", 1),
    "rotations": ("float64", 3),
    "root": ("float64", 2),
    "contacts": ("bool", 2),
    "weights": ("float64", 1),
    "cand_src": ("int32", 1),
    "cand_dst": ("int32", 1),
    "cand_dist": ("float32", 1),
    "labels": ("bool", 2),
    "clip_frame_times": ("float64", 1),
    "bridge_src": ("int32", 1),
    "bridge_dst": ("int32", 1),
    "bridge_dist": ("float32", 1),
}
#: the arrays of version 1 files (written before labels and bridges)
_ARRAYS_V1 = {
    k: v
    for k, v in _ARRAYS.items()
    if k not in ("labels", "clip_frame_times", "bridge_src", "bridge_dst", "bridge_dist")
}
_META = "meta"
_MEMBERS = {f"{k}.npy" for k in (*_ARRAYS, _META)}
_META_KEYS_V1 = {
    "format",
    "version",
    "settings",
    "names",
    "orders",
    "clip_names",
    "counts",
    "warnings",
    "arrays",
    "checksum",
}
_META_KEYS = _META_KEYS_V1 | {"label_names"}
_ORDERS = {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX", ""}
_CHUNK = 1 << 20  # values checked per step (bounded temporaries)
MAP_BYTES = 256 << 20  # databases larger than this are memory-mapped rather than read into memory


def _digest(a: np.ndarray) -> str:
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(np.ascontiguousarray(a).reshape(-1).view(np.uint8).data)
    return h.hexdigest()


def _meta_digest(meta: dict) -> str:
    body = {k: v for k, v in meta.items() if k != "checksum"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def save_database(db: Database, path: str | os.PathLike[str]) -> None:
    """Write db to path: refused (DatabaseError) when its values are out of range; written to a
    temporary file, read back and checked, then renamed into place, so a file avatar cannot
    read is never left at `path`."""
    problem = database_problem(db)
    if problem:
        raise DatabaseError(path, f"refusing to write an inconsistent database: {problem}")
    arrays = {k: np.ascontiguousarray(np.asarray(getattr(db, k), dtype=dt)) for k, (dt, _) in _ARRAYS.items()}
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "settings": db.settings.to_json(),
        "names": list(db.names),
        "orders": list(db.orders),
        "clip_names": list(db.clip_names),
        "counts": {k: int(v) for k, v in db.counts.items()},
        "warnings": list(db.warnings),
        "label_names": list(db.label_names),
        "arrays": {k: {"dtype": a.dtype.str, "shape": list(a.shape), "sha256": _digest(a)} for k, a in arrays.items()},
    }
    meta["checksum"] = _meta_digest(meta)
    arrays[_META] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    path = os.fspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]  # no array is named allow_pickle
        try:
            _load(tmp, verify=False)
        except _Bad as exc:  # pragma: no cover - what we write we read; this guards the promise
            raise DatabaseError(path, f"the written file does not read back: {exc}") from None
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)


# ---- reading: the zip container ---------------------------------------------------------------
class _Bad(Exception):
    """Internal: the file is not acceptable (becomes a DatabaseError with the path)."""


def _members(fh: typing.BinaryIO, size: int, buf: typing.Any, cap: int) -> dict[str, memoryview]:
    """Each member's bytes (views into the mapped file for stored members), checked against
    the file and the limits before anything is inflated."""
    try:
        # the end record alone (zipfile's own reader of it): refuse a huge directory before reading it
        zf: typing.Any = zipfile
        end = zf._EndRecData(fh)
        if end is not None and end[zf._ECD_ENTRIES_TOTAL] > len(_MEMBERS):
            raise _Bad(f"not an avatar motion database ({end[zf._ECD_ENTRIES_TOTAL]} members)")
        z = zipfile.ZipFile(fh)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError, struct.error):
        raise _Bad("not an avatar motion database (make one with avatar db create)") from None
    infos = z.infolist()
    names = [i.filename for i in infos]
    if "meta.npy" not in names:
        raise _Bad("not an avatar motion database (no metadata)")
    unknown = sorted(set(names) - _MEMBERS)
    if unknown or len(names) != len(set(names)):
        what = f"unexpected members {[n[:40] for n in unknown[:5]]}" if unknown else "a member appears twice"
        raise _Bad(f"not an avatar motion database ({what})")
    inflated = 0
    out = {}
    for info in infos:
        name = info.filename
        if info.flag_bits & 0x41:
            raise _Bad(f"member {name} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise _Bad(
                f"member {name} uses compression method {info.compress_type}; only stored or deflated members are read"
            )
        local = info.header_offset
        if not 0 <= local <= size - 30:
            raise _Bad(f"member {name} lies outside the file")
        sig, *_, nlen, xlen = struct.unpack_from("<4s5H3I2H", buf, local)
        start = local + 30 + nlen + xlen
        if sig != b"PK\x03\x04" or bytes(buf[local + 30 : local + 30 + nlen]).decode("utf-8", "replace") != name:
            raise _Bad(f"member {name}: its local header is damaged")
        if start + info.compress_size > size or info.compress_size < 0 or info.file_size < 0:
            raise _Bad(f"member {name} claims more bytes than the file has (truncated?)")
        raw = buf[start : start + info.compress_size]
        if info.compress_type == zipfile.ZIP_STORED:
            if info.compress_size != info.file_size:
                raise _Bad(f"member {name}: stored size {info.compress_size} differs from its size {info.file_size}")
            out[name] = raw
            continue
        inflated += info.file_size
        if inflated > cap:
            raise _Bad(
                f"member {name} inflates to {info.file_size:,} bytes; compressed members may total at most {cap:,} "
                "bytes (raise it with AVATAR_MAX_INFLATED_BYTES=N)"
            )
        if name == "meta.npy" and info.file_size > limits.MAX_META_BYTES + limits.MAX_NPY_HEADER:
            raise _Bad(f"metadata inflates to {info.file_size:,} bytes; the limit is {limits.MAX_META_BYTES:,}")
        out[name] = _inflate(name, raw, info.file_size, info.CRC)
    return out


def _inflate(name: str, raw: memoryview, size: int, crc: int) -> memoryview:
    """A deflated member, inflated in bounded steps that never go past its declared size."""
    d = zlib.decompressobj(-15)
    out = bytearray()
    pos, step = 0, 1 << 22
    try:
        while not d.eof:
            if d.unconsumed_tail:
                data = d.unconsumed_tail
            elif pos < len(raw):
                data, pos = raw[pos : pos + step], pos + step
            else:
                break
            out += d.decompress(data, size - len(out) + 1)
            if len(out) > size:
                raise _Bad(f"member {name} inflates to more than its declared {size} bytes")
    except zlib.error as exc:
        raise _Bad(f"member {name}: damaged compressed data ({exc})") from None
    if len(out) != size or not d.eof:
        raise _Bad(f"member {name} is truncated: {len(out)} of {size} bytes")
    if zlib.crc32(out) != crc:
        raise _Bad(f"member {name}: CRC mismatch (the file was modified)")
    return memoryview(out)


# ---- reading: .npy members ----------------------------------------------------------------------
_NPY_HEADER = re.compile(
    rb"\{'descr': '(?P<descr>[<>|=][A-Za-z][0-9]{0,2})', 'fortran_order': (?P<fortran>False|True), "
    rb"'shape': \((?P<shape>(?:[0-9]{1,19}, )*(?:[0-9]{1,19},?)?)\), \} *\n"
)


def _npy(name: str, data: memoryview, dtype: str, ndim: int) -> np.ndarray:
    """The array in a .npy member: header matched exactly, sizes exact, no pickle; a view, not a copy."""
    if len(data) < 10 or bytes(data[:6]) != b"\x93NUMPY":
        raise _Bad(f"array {name} is not a .npy array (pickled or foreign data is never loaded)")
    major, minor = data[6], data[7]
    if (major, minor) not in ((1, 0), (2, 0), (3, 0)):
        raise _Bad(f"array {name}: unknown .npy version {major}.{minor}")
    hlen, at = (struct.unpack_from("<H", data, 8)[0], 10) if major == 1 else (struct.unpack_from("<I", data, 8)[0], 12)
    if hlen > limits.MAX_NPY_HEADER or at + hlen > len(data):
        raise _Bad(f"array {name}: its header is damaged ({hlen} bytes)")
    m = _NPY_HEADER.fullmatch(bytes(data[at : at + hlen]))
    if m is None:
        raise _Bad(f"array {name}: its header is damaged or not in the form numpy writes")
    want = np.dtype(dtype)
    if m["descr"].decode() != want.str:
        raise _Bad(
            f"array {name} holds {m['descr'].decode()!r}; expected {want.str!r} "
            "(Python objects, pickle, are never loaded)"
        )
    if m["fortran"] != b"False":
        raise _Bad(f"array {name} is in Fortran order")
    shape = tuple(int(s) for s in m["shape"].replace(b",", b" ").split())
    if len(shape) != ndim:
        raise _Bad(f"array {name} has {len(shape)} dimensions; expected {ndim}")
    count = math.prod(shape)
    body = len(data) - at - hlen
    if count * want.itemsize != body:
        raise _Bad(f"array {name} declares shape {shape} ({count * want.itemsize} bytes) but holds {body} bytes")
    return np.frombuffer(data, dtype=want, count=count, offset=at + hlen).reshape(shape)


# ---- reading: metadata --------------------------------------------------------------------------
def _refuse_constant(name: str) -> typing.NoReturn:
    raise ValueError(f"{name} is not a number JSON allows")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"{text[:20]} is too large")
    return v


def _meta(raw: memoryview) -> dict:
    if len(raw) > limits.MAX_META_BYTES:
        raise _Bad(
            f"metadata is {len(raw):,} bytes; the limit is {limits.MAX_META_BYTES:,} "
            "(raise it with AVATAR_MAX_META_BYTES=N)"
        )
    text = bytes(_npy("meta", raw, "uint8", 1))
    depth = limits.json_depth(text)
    if depth > limits.MAX_JSON_DEPTH:
        raise _Bad(f"metadata is nested {depth} levels deep; the limit is {limits.MAX_JSON_DEPTH}")
    try:
        meta = json.loads(text.decode("utf-8"), parse_constant=_refuse_constant, parse_float=_finite_float)
    except (UnicodeDecodeError, ValueError) as exc:
        raise _Bad(f"metadata is not valid JSON ({str(exc)[:80]})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise _Bad("not an avatar motion database")
    if meta.get("version") not in (1, VERSION):
        raise _Bad(
            f"database format version {str(meta.get('version'))[:20]!r}; this avatar reads versions 1 to {VERSION}"
        )
    if json.dumps(meta).encode() != text:
        raise _Bad("metadata is not in the form avatar writes (padded or edited: the file was modified)")
    keys = _META_KEYS if meta["version"] == VERSION else _META_KEYS_V1
    if set(meta) != keys:
        raise _Bad(f"metadata keys {sorted(set(meta) ^ keys)[:5]} are wrong")
    if meta["checksum"] != _meta_digest(meta):
        raise _Bad("metadata checksum mismatch (the file was modified)")
    _schema(meta)
    return meta


def _strings(v: object, what: str, limit: int) -> None:
    if not isinstance(v, list) or not all(isinstance(s, str) and len(s) <= limit for s in v):
        raise _Bad(f"metadata {what} must be a list of strings of at most {limit} characters")


def _schema(meta: dict) -> None:
    _strings(meta["names"], "names", limits.MAX_NAME)
    _strings(meta["clip_names"], "clip_names", 4096)
    _strings(meta["warnings"], "warnings", 4096)
    _strings(meta["orders"], "orders", 3)
    _strings(meta.get("label_names", []), "label_names", 64)
    if not set(meta["orders"]) <= _ORDERS:
        raise _Bad("metadata orders must be Euler orders like 'ZXY'")
    c = meta["counts"]
    if not isinstance(c, dict) or not all(type(v) is int and v >= 0 for v in c.values()):
        raise _Bad("metadata counts must be whole numbers >= 0")
    a = meta["arrays"]
    if not isinstance(a, dict) or set(a) != set(_ARRAYS if meta["version"] == VERSION else _ARRAYS_V1):
        raise _Bad("metadata arrays must list exactly the database's arrays")
    for k, info in a.items():
        if not (
            isinstance(info, dict)
            and set(info) == {"dtype", "shape", "sha256"}
            and isinstance(info["shape"], list)
            and all(type(s) is int and s >= 0 for s in info["shape"])
            and isinstance(info["sha256"], str)
        ):
            raise _Bad(f"metadata for array {k} is malformed")
    s = meta["settings"]
    if not isinstance(s, dict) or not isinstance(s.get("weights", {}), dict):
        raise _Bad("metadata settings must be an object")
    for k, v in [*s.items(), *s.get("weights", {}).items()]:
        if isinstance(v, float) and not math.isfinite(v):  # (NaN/Infinity are refused by the parser already)
            raise _Bad(f"setting {k} is not finite")


# ---- reading: the whole file --------------------------------------------------------------------
def load_database(path: str | os.PathLike[str], *, verify_checksums: bool = True) -> Database:
    """Read and verify a .avdb file; DatabaseError if it is not exactly what save wrote.

    Arrays are read-only views of the memory-mapped file. `verify_checksums=False` skips
    the SHA-256 of the arrays (the metadata's own checksum and every range check still run).
    """
    try:
        return _load(path, verify_checksums)
    except DatabaseError:
        raise
    except _Bad as exc:
        raise DatabaseError(path, str(exc)) from None
    except MemoryError:
        raise DatabaseError(path, "not enough memory to read this database") from None
    except Exception as exc:  # noqa: BLE001 - the boundary: anything a hostile file causes is a DatabaseError
        raise DatabaseError(path, f"unreadable database file ({type(exc).__name__}: {str(exc)[:120]})") from None


def _load(path: str | os.PathLike[str], verify: bool) -> Database:
    try:
        fh = limits.open_regular(path, "database")
    except limits.LimitError as exc:
        raise DatabaseError(path, str(exc).removeprefix(f"{os.fsdecode(path)}: ")) from None
    except OSError as exc:
        raise DatabaseError(path, f"cannot read: {exc.strerror or exc}") from None
    with fh:
        size = os.fstat(fh.fileno()).st_size
        if size == 0:
            raise _Bad("the file is empty")
        if size > MAP_BYTES:  # big: mapped, not read (pages come in as they are used)
            buf = memoryview(mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ))
        else:  # small: read, so a file rewritten in place later (cp over it) cannot fault a mapping
            buf = memoryview(fh.read(size + 1))
            if len(buf) != size:
                raise _Bad("the file changed while it was read")
        fh.seek(0)
        if bytes(buf[:4]) != b"PK\x03\x04":
            raise _Bad("not an avatar motion database (make one with avatar db create)")
        members = _members(fh, size, buf, limits.MAX_INFLATED_BYTES)
    meta = _meta(members.pop("meta.npy"))
    kinds = _ARRAYS if meta["version"] == VERSION else _ARRAYS_V1
    missing = sorted(set(kinds) - {n[:-4] for n in members})
    if missing or len(members) != len(kinds):
        raise _Bad(f"missing arrays {missing}" if missing else "members that this version does not have")
    arrays = {}
    for k, (dt, nd) in kinds.items():
        a = _npy(k, members[f"{k}.npy"], dt, nd)
        if list(a.shape) != meta["arrays"][k]["shape"] or meta["arrays"][k]["dtype"] != a.dtype.str:
            raise _Bad(f"array {k} has the wrong type or shape")
        if verify and _digest(a) != meta["arrays"][k]["sha256"]:
            raise _Bad(f"array {k} checksum mismatch (the file was modified)")
        arrays[k] = a
    try:
        settings = Settings.from_json(meta["settings"])
    except (TypeError, ValueError) as exc:
        raise _Bad(f"settings: {str(exc)[:120]}") from None
    _check_settings(settings)
    db = Database(
        settings,
        tuple(meta["names"]),
        arrays["parents"],
        arrays["offsets"],
        arrays["end_parents"],
        arrays["end_offsets"],
        tuple(meta["orders"]),
        tuple(meta["clip_names"]),
        arrays["clip_ranges"],
        arrays["starts"],
        arrays["rotations"],
        arrays["root"],
        arrays["contacts"],
        arrays["weights"],
        arrays["cand_src"],
        arrays["cand_dst"],
        arrays["cand_dist"],
        dict(meta["counts"]),
        tuple(meta["warnings"]),
        *_labels_and_bridges(meta, arrays),
    )
    problem = database_problem(db)
    if problem:
        raise _Bad(f"inconsistent database: {problem}")
    return db


def _labels_and_bridges(meta: dict, arrays: dict) -> tuple:
    """label_names, labels, clip_frame_times and the bridges of a file; a version 1 file (from
    before labels) gets its labels from its clips' folders and no bridges."""
    if meta["version"] == VERSION:
        keys = ("labels", "clip_frame_times", "bridge_src", "bridge_dst", "bridge_dist")
        return (tuple(meta["label_names"]), *(arrays[k] for k in keys))
    starts = arrays["starts"]
    cats = [category(n) for n in meta["clip_names"]]
    names = tuple(sorted({c for c in cats if c}))
    labels = np.zeros((int(starts[-1]), len(names)), bool)
    for c, cat in enumerate(cats):
        if cat:
            labels[starts[c] : starts[c + 1], names.index(cat)] = True
    z = np.zeros(0, np.int32)
    return names, labels, np.zeros(len(cats)), z, z, np.zeros(0, np.float32)


def old_format_note(db: Database) -> str | None:
    """One line for a database whose frames could not all be labelled (a version 1 file whose
    clips have no folder), saying how to rebuild it; None otherwise."""
    unlabelled = int(np.count_nonzero(~db.labels.any(axis=1))) if db.labels.size or db.num_frames else 0
    if not unlabelled or db.clip_frame_times.any():
        return None
    return (
        f"{unlabelled} of {db.num_frames} frames have no label: this database was written before labels and "
        "its clips have no folder; rebuild it from the archive with avatar db create DB --base ARCHIVE/*/*.bvh"
    )


def _check_settings(s: Settings) -> None:
    for f in dataclasses.fields(s):
        v = getattr(s, f.name)
        if isinstance(v, (bool, str)) or f.name == "weights":  # names are checked by Settings itself
            continue
        low = -1 if f.name in ("max_per_frame", "ann_recall") else 0  # -1: the default cap; not measured
        if not isinstance(v, (int, float)) or not math.isfinite(v) or v < low:
            raise _Bad(f"setting {f.name} = {str(v)[:20]} is out of range")
    if not all(math.isfinite(w) and w >= 0 for _, w in s.weights):
        raise _Bad("joint weights in the settings must be finite and >= 0")


def _chunks(a: np.ndarray) -> typing.Iterator[np.ndarray]:
    flat = a.reshape(-1, *a.shape[-1:]) if a.ndim > 1 else a
    for i in range(0, len(flat), _CHUNK):
        yield flat[i : i + _CHUNK]


def _all(a: np.ndarray, test: typing.Callable[[np.ndarray], np.ndarray]) -> bool:
    return all(bool(test(c).all()) for c in _chunks(a))


def database_problem(db: Database) -> str | None:
    """What is wrong with a database's values (None when nothing): shapes that do not fit,
    indices outside their arrays, non-finite or out-of-range numbers. Memory stays bounded."""
    F, J = db.rotations.shape[:2]
    C = len(db.clip_names)
    M = limits.MAX_METRES
    if not (1 <= J <= limits.MAX_JOINTS):
        return f"{J} joints (1 to {limits.MAX_JOINTS} allowed)"
    if F < 1 or F > limits.MAX_DATABASE_FRAMES:
        return f"{F} frames (1 to {limits.MAX_DATABASE_FRAMES} allowed)"
    if not (J == len(db.names) == len(db.orders) == len(db.parents) == len(db.offsets) == len(db.weights)):
        return "the joint arrays differ in length"
    if (
        db.rotations.shape != (F, J, 4)
        or db.root.shape != (F, 3)
        or db.contacts.shape != (F, 2)
        or db.offsets.shape != (J, 3)
    ):
        return "the frame arrays differ in shape"
    if db.clip_ranges.shape != (C, 2) or db.starts.shape != (C + 1,) or C < 1:
        return "the clip arrays do not fit the clip names"
    if db.starts[0] != 0 or db.starts[-1] != F or np.any(np.diff(db.starts) < 0):
        return "clip starts are not 0 .. frames in order"
    if np.any(db.clip_ranges < 0) or np.any(db.clip_ranges[:, 1] < db.clip_ranges[:, 0]):
        return "clip ranges are not ordered frame ranges"
    if db.parents[0] != -1 or np.any(db.parents[1:] < 0) or np.any(db.parents[1:] >= np.arange(1, J)):
        return "joint parents are not a tree listed root first"
    if not (len(db.cand_src) == len(db.cand_dst) == len(db.cand_dist)):
        return "the transition arrays differ in length"
    if len(db.cand_src) and not (
        db.cand_src.min() >= 0 and db.cand_dst.min() >= 0 and db.cand_src.max() < F - 1 and db.cand_dst.max() < F
    ):
        return "a transition names a frame outside the database"
    if db.end_offsets.shape != (len(db.end_parents), 3):
        return "end sites do not fit"
    if len(db.end_parents) and not (db.end_parents.min() >= 0 and db.end_parents.max() < J):
        return "an end site names a joint outside the skeleton"
    if not (_all(db.offsets, lambda c: np.abs(c) <= M) and _all(db.end_offsets, lambda c: np.abs(c) <= M)):
        return f"a bone offset is not finite or beyond {M:g} m"
    if not _all(db.root, lambda c: np.abs(c) <= M):
        return f"a root position is not finite or beyond {M:g} m"
    tol = limits.UNIT_QUATERNION_TOLERANCE
    if not _all(db.rotations, lambda c: np.abs(np.einsum("ij,ij->i", c, c) - 1.0) <= tol):  # NaN fails too
        return "a rotation is not a unit quaternion"
    if not _all(db.contacts.view(np.uint8), lambda c: c <= 1):
        return "foot contacts are not true/false"
    if not _all(db.weights, lambda c: (c >= 0) & np.isfinite(c)):
        return "a joint weight is negative or not finite"
    if not _all(db.cand_dist, lambda c: (c >= 0) & np.isfinite(c)):
        return "a transition distance is negative or not finite"
    if db.labels.shape != (F, len(db.label_names)) or len(set(db.label_names)) != len(db.label_names):
        return "the labels do not fit the frames"
    if db.clip_frame_times.shape != (C,) or not _all(db.clip_frame_times, lambda c: (c >= 0) & (c < 3600)):
        return "a clip's frame time is out of range"
    B = len(db.bridge_src)
    if not (B == len(db.bridge_dst) == len(db.bridge_dist)):
        return "the bridge arrays differ in length"
    if B and not (
        db.bridge_src.min() >= 0
        and db.bridge_dst.min() >= 0
        and db.bridge_src.max() < F - 1
        and db.bridge_dst.max() < F
    ):
        return "a bridge names a frame outside the database"
    if not _all(db.bridge_dist, lambda c: (c >= 0) & np.isfinite(c)):
        return "a bridge distance is negative or not finite"
    return None
