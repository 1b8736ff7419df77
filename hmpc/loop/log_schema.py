"""The run log's schema: every key of a dance's ``log.npz``, how it is written, loaded, checked, and
what is derived from it (footsteps, yaw, support polygons).

`KEYS` is the table: each `Key` gives a name, its shape (symbols: ``n`` control cycles, ``s``
solves, ``k`` key frames, ``j`` joints, ``nu`` / ``nx`` the WB-MPC's input / state size), the dtype
it is stored in, its unit and what it is. Four groups:

* raw: what the control loop records at 1 kHz (`hmpc.loop.run_log.RunRecorder`);
* signal: the figure signals derived from the raw records after the run
  (`hmpc.loop.run_log.derive_signals`): measured (no prefix), reference (``ref_``), CD-MPC
  (``cd_``) and WB-MPC (``wb_``);
* solve: one row per MPC solve;
* run: once per run: key-frame times, joint names, the schema version, the effective options
  (`HybridOptions` with its CD-MPC and WB-MPC options and weights, as JSON) and the robot and
  choreography danced (JSON).

Feet are ordered (left, right); positions, velocities and forces are in the world frame.

Precision. A run is held in memory at float64 (the summary is computed there). ``log.npz``
keeps float64 for the times and the measured state (what an exact replay needs) and the
per-solve times, and stores the derived signals and the other raw records in float32: rounded
to nearest, so within a relative `F32_RTOL` (2^-24, 7 significant digits) of the float64 value:
under 1 µm for a position within 10 m, 1e-5 kg m²/s for an angular momentum under 100, 2e-4 N
for a force under 3 kN. The applied WB-MPC state x*(t) and its R̄ and the reference base orientation (`stored`
False) are kept in memory only: the figures use what is derived from them (wb_com, wb_L, wb_zmp; the summary's
base rotation error).

`write` and `load` check a log by one set of rules (`validate`): every stored key present, no
unknown key, each shape as in the table with its symbols consistent, the schema version this
module reads. A bad or old log is an InputError naming the file and the key.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from hmpc.errors import InputError
from hmpc.loop.support import convex_hull, inside, sole_corners
from hmpc.robot.meta import SIDES
from hmpc.rotations import matrix_to_rpy, quat_to_matrix, rpy_to_matrix

SCHEMA_VERSION = 2  # 2: solve_violation
LOG_NAME = "log.npz"  # in a run folder
F32_RTOL = 2.0**-24  # relative rounding error of a float32 key (half a unit in the last place)

RAW, SIGNAL, SOLVE, RUN = "raw", "signal", "solve", "run"


@dataclass(frozen=True)
class Key:
    """One key of the run log: shape (ints and dimension symbols), stored dtype ("f8", "f4", "bool",
    "i4", "i8" or "U": text), unit, group and meaning; `stored` False: in memory only."""

    name: str
    shape: tuple[int | str, ...]
    dtype: str
    unit: str
    group: str
    doc: str
    stored: bool = True


def _keys(group: str, rows: tuple[str, ...], *specs: tuple) -> list[Key]:
    """Keys of one group: each spec is (name, per-row shape, dtype, unit, doc[, stored])."""
    return [Key(name, rows + tuple(shape), dtype, unit, group, doc, *rest)
            for name, shape, dtype, unit, doc, *rest in specs]


N = ("n",)
KEYS: tuple[Key, ...] = tuple(
    _keys(RAW, N,
          ("t", (), "f8", "s", "simulation time of the control cycle"),
          ("base_pos", (3,), "f8", "m", "measured base position, world"),
          ("base_quat", (4,), "f8", "1", "measured base orientation (w, x, y, z), world"),
          ("theta", ("j",), "f8", "rad", "measured joint angles, robot joint order"),
          ("base_vel", (3,), "f8", "m/s", "measured base linear velocity, world"),
          ("base_omega", (3,), "f8", "rad/s", "measured base angular velocity, world"),
          ("dtheta", ("j",), "f8", "rad/s", "measured joint rates"),
          ("tau", ("j",), "f4", "N m", "joint torques commanded (after saturation)"),
          ("saturated", (), "bool", "1", "a commanded torque was clipped at its limit"),
          ("foot_force", (2, 3), "f4", "N", "measured contact force on each sole, world"),
          ("foot_cop", (2, 3), "f4", "m", "measured centre of pressure of each sole, world (nan without load)"),
          ("wb_u", ("nu",), "f4", "SI", "applied WB-MPC input u*(t): joint accelerations, sole forces and moments"),
          ("wb_x", ("nx",), "f8", "SI", "applied WB-MPC state x*(t) (its q relative to wb_r_bar)", False),
          ("wb_r_bar", (3, 3), "f8", "1", "base rotation R̄ the applied WB-MPC state's q is relative to", False),
          ("cd_plan", (), "i4", "1", "index of the CD-MPC plan current in the cycle (0: the first solve)"),
          ("push_force", (3,), "f4", "N", "external force of the pushes (hmpc.loop.perturb), world, averaged over "
                                          "the cycle: its impulse / 1 ms (zero without a push)")) +
    _keys(SIGNAL, N,
          ("com", (3,), "f4", "m", "measured CoM, world"),
          ("L", (3,), "f4", "kg m^2/s", "measured angular momentum about the CoM, world axes"),
          ("L_hat", (3,), "f4", "kg m^2/s", "measured local angular momentum of the joint motion, base axes"),
          ("zmp", (2,), "f4", "m", "measured ZMP (x, y) on the ground (nan without vertical load)"),
          ("contact", (2,), "bool", "1", "a sole carries over 1 N vertically"),
          ("foot_pose_pos", (2, 3), "f4", "m", "measured sole frame positions, world"),
          ("foot_pose_rot", (2, 3, 3), "f4", "1", "measured sole frame rotations, world"),
          ("ref_com", (3,), "f4", "m", "reference CoM (choreography's clock), world"),
          ("ref_L", (3,), "f4", "kg m^2/s", "reference angular momentum about the CoM, world axes"),
          ("ref_L_hat", (3,), "f4", "kg m^2/s", "reference local angular momentum, base axes"),
          ("ref_theta", ("j",), "f4", "rad", "reference joint angles"),
          ("ref_foot_pos", (2, 3), "f4", "m", "reference sole positions, world"),
          ("ref_foot_quat", (2, 4), "f4", "1", "reference sole orientations (w, x, y, z), world"),
          ("ref_base_quat", (4,), "f8", "1", "reference base orientation (w, x, y, z), world (choreography's clock; "
                                            "the summary's base_rot_rms_err)", False),
          ("ref_stance", (2,), "bool", "1", "reference sole in stance over the key-frame interval (footsteps)"),
          ("ref_zmp", (2,), "f4", "m", "reference ZMP: the reference CoM's ground projection (no key-frame impulses)"),
          ("cd_com", (3,), "f4", "m", "CD-MPC planned CoM, world"),
          ("cd_L", (3,), "f4", "kg m^2/s", "CD-MPC planned angular momentum, world axes"),
          ("cd_zmp", (2,), "f4", "m", "CD-MPC planned ZMP on the ground"),
          ("cd_foot_pos", (2, 3), "f4", "m", "CD-MPC planned footsteps of the current interval, world"),
          ("wb_com", (3,), "f4", "m", "WB-MPC CoM of the applied solution, world"),
          ("wb_L", (3,), "f4", "kg m^2/s", "WB-MPC angular momentum about the CoM of the applied solution"),
          ("wb_zmp", (2,), "f4", "m", "WB-MPC ZMP of the applied solution's wrenches")) +
    _keys(SOLVE, ("s",),
          ("solve_kind", (), "U", "", '"cd" or "wb"'),
          ("solve_start", (), "f8", "s", "simulation time the solve starts at"),
          ("solve_ms", (), "f8", "ms", "wall-clock solve time"),
          ("solve_iterations", (), "i8", "1", "solver iterations"),
          ("solve_ok", (), "bool", "1", "CD-MPC: converged within its iterations; WB-MPC: finite"),
          ("solve_thread", (), "i8", "1", "WB-MPC thread (0 for the CD-MPC)"),
          ("solve_violation", (), "f8", "1", "max violation of the MPC's constraints at its solution (normalized "
                                            "rows: formulations.contact)")) +
    _keys(RUN, (),
          ("key_times", ("k",), "f8", "s", "the choreography's key-frame times"),
          ("joint_names", ("j",), "U", "", "the robot's joints, in the order of theta"),
          ("schema_version", (), "i8", "1", f"this table's version ({SCHEMA_VERSION})"),
          ("options", (), "U", "JSON", "effective HybridOptions (dataclasses.asdict), weights included"),
          ("run_info", (), "U", "JSON", "robot, choreography (name, source, content digest), mode, hmpc version, "
                                        "perturbations as applied (hmpc.loop.perturb; absent without)"))
)
SPECS: dict[str, Key] = {k.name: k for k in KEYS}
STORED = tuple(k.name for k in KEYS if k.stored)
SIGNAL_KEYS = tuple(k.name for k in KEYS if k.group == SIGNAL)
STORAGE = {"f8": np.float64, "f4": np.float32, "bool": np.bool_, "i4": np.int32, "i8": np.int64, "U": np.str_}


class Signals(dict):
    """The derived signals of a run (`SIGNAL_KEYS`, and ``t``) as arrays, one row per control cycle."""

    @property
    def t(self) -> np.ndarray:
        """Simulation time [s] of each row."""
        return self["t"]


def signals(log: Mapping[str, np.ndarray]) -> Signals:
    """The derived signals of a (complete) run log: every stored one, and those kept in memory only where `log` is
    a run's in memory (not loaded from its file)."""
    return Signals({"t": log["t"], **{name: log[name] for name in SIGNAL_KEYS if SPECS[name].stored or name in log}})


# ---- building a log -------------------------------------------------------------------------


def solve_columns(records: Sequence[Any]) -> dict[str, np.ndarray]:
    """The per-solve keys of solve records (`hmpc.loop.hybrid.SolveRecord`: kind, start, solve_ms,
    iterations, ok, thread, violation)."""
    return {"solve_kind": np.array([r.kind for r in records], dtype=str),
            "solve_start": np.array([r.start for r in records], dtype=float),
            "solve_ms": np.array([r.solve_ms for r in records], dtype=float),
            "solve_iterations": np.array([r.iterations for r in records], dtype=np.int64),
            "solve_ok": np.array([r.ok for r in records], dtype=bool),
            "solve_thread": np.array([r.thread for r in records], dtype=np.int64),
            "solve_violation": np.array([r.violation for r in records], dtype=float)}


def run_columns(key_times: np.ndarray, joint_names: Sequence[str], options: Any, run_info: Mapping) -> dict:
    """The per-run keys: key-frame times [s], joint names, schema version, options (a dataclass) and
    run identification (`run_identity`) as JSON."""
    return {"key_times": np.asarray(key_times, dtype=float), "joint_names": np.array(list(joint_names), dtype=str),
            "schema_version": np.array(SCHEMA_VERSION, dtype=np.int64),
            "options": np.array(json.dumps(asdict(options), default=_jsonable)),
            "run_info": np.array(json.dumps(dict(run_info), default=_jsonable))}


def run_identity(robot, choreo, **extra) -> dict:
    """What identifies a run's robot (name, metadata and MJCF paths, joints) and choreography (name,
    source, key frames, a SHA-256 of its key-frame arrays, its contact surfaces: point [m], normal, friction,
    world, and its contacts: per foot the runs of one contact kind, `Choreography.contact_intervals`, then the hold
    after the last key frame in that key's kind, its end null), with `extra` items (mode, ...)."""
    digest = hashlib.sha256()
    for name in ("times", "transition", "base_pos", "base_quat", "joints", "foot_pos", "foot_quat", "contact"):
        digest.update(np.ascontiguousarray(getattr(choreo, name), dtype=float).tobytes())
    digest.update("\n".join(choreo.joint_names).encode())
    try:
        version = metadata.version("hmpc")
    except metadata.PackageNotFoundError:
        version = None
    return {"robot": robot.name, "robot_meta": str(robot.meta.path) if robot.meta.path else None,
            "robot_mjcf": str(robot.mjcf_path), "n_dof": robot.n_dof,
            "choreography": choreo.name, "choreography_source": str(choreo.source) if choreo.source else None,
            "n_keyframes": choreo.n_keyframes, "choreography_sha256": digest.hexdigest(),
            "surfaces": [{"point": [float(v) for v in s.point], "normal": [float(v) for v in s.normal],
                          "friction": float(s.friction)} for s in choreo.surfaces()],
            "contacts": _logged_contacts(choreo),
            "hmpc_version": version, **extra}


def _logged_contacts(choreo) -> dict[str, list[dict]]:
    """Per foot, the choreography's contact intervals {start, end [s], kind} and the hold after its last key frame
    (that key's kind, end None)."""
    runs = choreo.contact_intervals()
    hold = float(choreo.times[-1])
    return {side: runs[side] + [{"start": hold, "end": None, "kind": str(choreo.kind[-1, i])}]
            for i, side in enumerate(SIDES)}


def complete(log: Mapping[str, np.ndarray], dims: Mapping[str, int]) -> dict[str, np.ndarray]:
    """`log` with every per-cycle key it lacks as zero rows (a run stopped before its first cycle):
    `dims` gives the robot's sizes (j, nu, nx)."""
    out = dict(log)
    for key in KEYS:
        if key.name not in out and key.shape[:1] == N:
            out[key.name] = np.zeros([0, *(dims[d] if isinstance(d, str) else d for d in key.shape[1:])],
                                     dtype=STORAGE[key.dtype] if key.dtype != "f4" else float)
    return out


def write(path: Path, log: Mapping[str, np.ndarray]) -> Path:
    """Check a complete in-memory log (`validate`) and write its stored keys to `path` (.npz,
    compressed) in their stored dtypes; returns `path`."""
    path = Path(path)
    validate(log, f"the log to write to {path}", stored=False)
    arrays = {name: np.asarray(log[name]).astype(STORAGE[SPECS[name].dtype]) for name in STORED}
    with path.open("wb") as f:
        np.savez_compressed(f, **arrays)
    return path


def load(path: Path, joint_names: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """The arrays of a run log file, checked (`validate`; and against a robot's `joint_names` when
    given). A missing, unreadable, old or malformed log is an InputError naming the file."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            log = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise InputError(path, f"no such run log (`hmpc dance --out DIR` writes DIR/{LOG_NAME})") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(path, f"not a run log (a NumPy .npz archive): {exc}") from None
    validate(log, path)
    if joint_names is not None and list(log["joint_names"]) != list(joint_names):
        raise InputError(path, f"joint_names: the log's {len(log['joint_names'])} joints are not the robot's "
                               f"{len(joint_names)} ({', '.join(list(joint_names)[:3])}, ...)")
    return log


def validate(log: Mapping[str, np.ndarray], where: str | Path, stored: bool = True) -> dict[str, int]:
    """Check `log` against the schema; returns the sizes of its dimensions (n, s, k, j, ...).
    `stored`: a loaded file (the stored keys, in their stored dtypes), else an in-memory log (every
    key, numbers of any width). InputError naming `where` and the key otherwise."""
    version = log.get("schema_version")
    if version is None:
        raise InputError(where, f"schema_version: missing: a run log of an older hmpc, before logs recorded their "
                                f"schema (this hmpc reads version {SCHEMA_VERSION}); dance the run again")
    if _version(version) != SCHEMA_VERSION:
        raise InputError(where, f"schema_version: {version}, this hmpc reads version {SCHEMA_VERSION}")
    expected = STORED if stored else tuple(SPECS)
    missing = [name for name in expected if name not in log]
    if missing:
        raise InputError(where, f"{', '.join(missing)}: missing (not a complete run log)")
    unknown = sorted(set(log) - set(expected))
    if unknown:
        raise InputError(where, f"{', '.join(unknown)}: not a key of run log schema version {SCHEMA_VERSION}")
    dims: dict[str, int] = {}
    for name in expected:
        _check_key(SPECS[name], np.asarray(log[name]), dims, where, stored)
    for name in ("options", "run_info"):
        try:
            ok = isinstance(json.loads(str(log[name])), dict)
        except json.JSONDecodeError:
            ok = False
        if not ok:
            raise InputError(where, f"{name}: not a JSON object")
    return dims


def _version(value) -> int | None:
    try:
        return int(value) if np.shape(value) == () else None
    except (TypeError, ValueError):
        return None


def _check_key(key: Key, value: np.ndarray, dims: dict[str, int], where, stored: bool) -> None:
    """The dtype and shape of one key (binding its dimension symbols in `dims` on first use)."""
    want = np.dtype(STORAGE[key.dtype])
    if stored:
        ok = value.dtype == want or (key.dtype == "U" and value.dtype.kind == "U")
    else:
        ok = value.dtype.kind in ("U", "S") if key.dtype == "U" else value.dtype.kind in "biuf"
    if not ok:
        raise InputError(where, f"{key.name}: dtype {value.dtype}, expected {want if key.dtype != 'U' else 'text'}")
    shape = value.shape
    if len(shape) != len(key.shape) or any(isinstance(d, int) and s != d for s, d in zip(shape, key.shape)) or any(
            dims.setdefault(d, s) != s for s, d in zip(shape, key.shape) if isinstance(d, str)):
        sizes = ", ".join(f"{d} = {dims[d]}" for d in key.shape if isinstance(d, str) and d in dims)
        raise InputError(where, f"{key.name}: shape {shape}, expected ({', '.join(map(str, key.shape))})"
                                + (f" with {sizes}" if sizes else ""))


def read_json(log: Mapping[str, np.ndarray], name: str) -> dict:
    """A JSON key of a checked log ("options" or "run_info") as a dict."""
    return json.loads(str(log[name]))


def robot_spec(log: Mapping[str, np.ndarray]) -> str | None:
    """The run's robot as a ROBOT argument: its metadata file where it exists here, else its name."""
    run = read_json(log, "run_info")
    meta = run.get("robot_meta")
    return meta if meta and Path(meta).is_file() else run.get("robot")


def require_rows(log: Mapping[str, np.ndarray], where: str | Path, what: str) -> None:
    """InputError unless the log has at least one control cycle (`what` it is needed for)."""
    if not len(log["t"]):
        raise InputError(where, f"t: no control cycle logged (the run stopped before its first): nothing to {what}")


def _jsonable(obj) -> Any:
    """A JSON stand-in for a value json cannot write: an array's list, else its text (a run is never lost to it)."""
    return obj.tolist() if hasattr(obj, "tolist") else str(obj)


# ---- derived ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Footstep:
    """One stance of a reference sole: log rows [i0, i1), times [t0, t1] [s] of its first and last row,
    the sole position [m] (world) and heading yaw [rad] of its middle row."""

    side: str
    i0: int
    i1: int
    t0: float
    t1: float
    center: np.ndarray
    yaw: float


def yaw(quat: np.ndarray) -> np.ndarray:
    """Heading [rad] of orientations (..., 4) (w, x, y, z): the angle of the rotated x axis in the ground plane."""
    return matrix_to_rpy(quat_to_matrix(quat))[..., 2]


def yaw_matrix(angle: float) -> np.ndarray:
    """Rotation (3, 3) about the world z axis by `angle` [rad]."""
    return rpy_to_matrix([0.0, 0.0, angle])


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The [start, end) index ranges where a 1-D bool mask is true."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def footsteps(log: Mapping[str, np.ndarray]) -> list[Footstep]:
    """The footsteps of the reference: each maximal run of rows where a sole is in stance
    (``ref_stance``), at its middle row's ``ref_foot_pos`` and the yaw of its ``ref_foot_quat``;
    ordered by start time (left first at a tie)."""
    t, stance = log["t"], np.asarray(log["ref_stance"], dtype=bool)
    out = []
    for i, side in enumerate(SIDES):
        for a, b in runs(stance[:, i]):
            mid = (a + b - 1) // 2
            out.append(Footstep(side, a, b, float(t[a]), float(t[b - 1]), np.asarray(log["ref_foot_pos"][mid, i],
                                dtype=float), float(yaw(log["ref_foot_quat"][mid, i]))))
    return sorted(out, key=lambda s: s.t0)


def support_polygon(log: Mapping[str, np.ndarray], k: int, soles: Mapping[str, tuple]) -> np.ndarray:
    """The support polygon (m, 2) [m] of row k: the counter-clockwise convex hull of the sole
    rectangles (x_min, x_max, y_min, y_max, sole frame; `soles` per side) in contact; (0, 2) in flight."""
    corners = [sole_corners(log["foot_pose_pos"][k, i], log["foot_pose_rot"][k, i], soles[s])
               for i, s in enumerate(SIDES) if log["contact"][k, i]]
    return convex_hull(np.concatenate(corners)) if corners else np.zeros((0, 2))


def zmp_in_support(log: Mapping[str, np.ndarray], soles: Mapping[str, tuple]) -> float | None:
    """Share of the logged cycles whose measured ZMP lies in the support polygon (None without a cycle)."""
    if "foot_pose_pos" not in log or not len(log["zmp"]):
        return None
    hits = sum(inside(log["zmp"][k], support_polygon(log, k, soles)) for k in range(len(log["zmp"])))
    return hits / len(log["zmp"])


def signed_distance(point: np.ndarray, hull: np.ndarray) -> float:
    """Signed distance [m] of a ground point (2,) from the boundary of a counter-clockwise convex polygon
    (m, 2), m >= 3: positive inside, negative outside (nan for a polygon of fewer corners: flight)."""
    if len(hull) < 3 or not np.all(np.isfinite(point)):
        return float("nan")
    a, b = hull, np.roll(hull, -1, axis=0)
    edge = b - a
    length = np.linalg.norm(edge, axis=1)
    rel = point - a
    # distance to each edge's line, positive on its inner (left) side
    line = (edge[:, 0] * rel[:, 1] - edge[:, 1] * rel[:, 0]) / length
    if np.all(line >= 0.0):
        return float(line.min())
    s = np.clip(np.sum(rel * edge, axis=1) / length**2, 0.0, 1.0)
    return -float(np.min(np.linalg.norm(rel - s[:, None] * edge, axis=1)))


def zmp_margins(log: Mapping[str, np.ndarray], soles: Mapping[str, tuple]) -> np.ndarray:
    """Per row, the measured ZMP's signed distance [m] from the support polygon's edge (`signed_distance`:
    negative outside; nan in flight or without a ZMP)."""
    return np.array([signed_distance(np.asarray(log["zmp"][k], dtype=float), support_polygon(log, k, soles))
                     for k in range(len(log["zmp"]))])


def push_windows(log: Mapping[str, np.ndarray]) -> list[dict]:
    """The pushes of a run as applied (`run_info` "perturbations" "push": time [s], duration [s], force [N],
    world, impulse [N s], direction [deg], body), [] for an unperturbed run."""
    return list(read_json(log, "run_info").get("perturbations", {}).get("push", []))


def key_table(keys: Iterable[Key] = KEYS) -> str:
    """The schema as a Markdown table (for the docs)."""
    rows = ["| key | shape | stored | unit | meaning |", "|---|---|---|---|---|"]
    rows += [f"| `{k.name}` | ({', '.join(map(str, k.shape))}) | {k.dtype if k.stored else 'memory only'} | "
             f"{k.unit} | {k.doc} |" for k in keys]
    return "\n".join(rows)


@dataclass(frozen=True)
class LoggedSurface:
    """A contact surface as a run log records it (`run_identity`): point [m], unit normal, friction; world."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    friction: float


def surfaces(log: Mapping[str, np.ndarray]) -> list[LoggedSurface]:
    """The contact surfaces of a run (floor first; none in a log of a run before contact surfaces)."""
    return [LoggedSurface(tuple(s["point"]), tuple(s["normal"]), float(s["friction"]))
            for s in read_json(log, "run_info").get("surfaces", [])]


# ---- contact kinds and the planned centre of pressure ------------------------------------------

COP_WEIGHT_SHARE = 0.02  # a planned CoP where the normal force is below this share of the robot's weight is nan
WRENCH_SIZE = 12  # the WB-MPC input's wrenches after its joint accelerations: f, eta of the left then the right sole
LINE_EDGE = {"toe": 1, "heel": 0}  # the sole rectangle's edge (index of x_max, x_min) a line contact is on


def contact_kinds(log: Mapping[str, np.ndarray]) -> np.ndarray:
    """(n, 2) str: each foot's contact kind (free, flat, toe, heel) at each row, from the choreography's contacts
    in `run_info` (`run_identity`: the run with start <= t < end, end None open); a log without them (a run before
    contact kinds): flat where the reference sole is in stance (``ref_stance``), else free."""
    t = np.asarray(log["t"], dtype=float)
    runs = read_json(log, "run_info").get("contacts")
    if not runs:
        return np.where(np.asarray(log["ref_stance"], dtype=bool), "flat", "free").astype("<U4")
    out = np.full((len(t), 2), "free", dtype="<U4")
    for i, side in enumerate(SIDES):
        for run in runs.get(side, []):
            end = np.inf if run["end"] is None else float(run["end"])
            out[(t >= float(run["start"])) & (t < end), i] = run["kind"]
    return out


def wb_wrenches(log: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The applied WB-MPC contact wrenches from ``wb_u`` (`formulations.whole_body.Layout` u: ddtheta (j), f_left,
    eta_left, f_right, eta_right): forces (n, 2, 3) [N] and moments (n, 2, 3) [N m] about each sole frame's origin,
    world axes; feet (left, right)."""
    u = np.asarray(log["wb_u"], dtype=float)
    j = len(log["joint_names"])
    if u.shape[1] != j + WRENCH_SIZE:
        raise ValueError(f"wb_u has {u.shape[1]} columns, not the {j} joint accelerations and {WRENCH_SIZE} wrenches")
    wrench = u[:, j:].reshape(len(u), 2, 2, 3)
    return wrench[:, :, 0], wrench[:, :, 1]


def cop_on_plane(force: np.ndarray, moment: np.ndarray, origin: np.ndarray, point: np.ndarray, normal: np.ndarray,
                 min_force: float) -> np.ndarray:
    """Centre of pressure [m] of wrenches (force f [N], moment eta [N m] about `origin` o) on the plane through
    `point` a with unit `normal` n: p = a + n x eta_a / (n . f), eta_a = eta - (a - o) x f, the point of the plane
    about which the wrench has no moment along the plane; nan where n . f < `min_force` [N]. Arrays (..., 3),
    broadcast; one frame (world)."""
    force, point, normal = np.asarray(force, float), np.asarray(point, float), np.asarray(normal, float)
    eta = np.asarray(moment, float) - np.cross(point - np.asarray(origin, float), force)
    fn = np.sum(normal * force, axis=-1, keepdims=True)
    loaded = fn >= min_force
    return np.where(loaded, point + np.cross(normal, eta) / np.where(loaded, fn, 1.0), np.nan)


def contact_planes(log: Mapping[str, np.ndarray], soles: Mapping[str, tuple],
                   kinds: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each foot's contact plane at each row: a point (n, 2, 3) [m] and unit normal (n, 2, 3), world. The normal
    is the logged contact surface's (`surfaces`) nearest the contact (of the floor and the surfaces within a sole
    length of it); the point, for a toe or heel contact (`kinds`, default `contact_kinds`), the line's centre
    o + R (x_edge, 0, 0) (o, R the measured sole frame, x_edge the sole's x_max or x_min), else o's projection on
    the surface."""
    kinds = contact_kinds(log) if kinds is None else kinds
    origin = np.asarray(log["foot_pose_pos"], dtype=float)
    rot = np.asarray(log["foot_pose_rot"], dtype=float)
    point, normal = origin.copy(), np.zeros_like(origin)
    for i, side in enumerate(SIDES):
        for kind, edge in LINE_EDGE.items():
            line = kinds[:, i] == kind
            point[line, i] += rot[line, i, :, 0] * soles[side][edge]
        s_point, s_normal = _nearest_surface(point[:, i], max(s[1] - s[0] for s in soles.values()), surfaces(log))
        flat = ~np.isin(kinds[:, i], tuple(LINE_EDGE))
        height = np.sum((point[:, i] - s_point) * s_normal, axis=-1, keepdims=True)
        point[flat, i] -= (height * s_normal)[flat]
        normal[:, i] = s_normal
    return point, normal


def _nearest_surface(points: np.ndarray, reach: float, logged: Sequence[LoggedSurface]) -> tuple[np.ndarray, ...]:
    """Per point (n, 3) [m], the point and normal (n, 3) of the surface whose plane is nearest it, of the floor
    and the other surfaces within `reach` [m] of their recorded point (the floor without a logged surface)."""
    floor = [s for s in logged if _is_floor(s)] or [LoggedSurface((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.0)]
    cands = floor[:1] + [s for s in logged if not _is_floor(s)]
    s_point, s_normal = np.array([s.point for s in cands], float), np.array([s.normal for s in cands], float)
    height = np.abs(np.einsum("nmi,mi->nm", points[:, None] - s_point, s_normal))
    far = np.linalg.norm(points[:, None] - s_point, axis=-1) > reach
    far[:, 0] = False  # the floor reaches everywhere
    best = np.argmin(np.where(far, np.inf, height), axis=1)
    return s_point[best], s_normal[best]


def _is_floor(s: LoggedSurface, tol: float = 1e-6) -> bool:
    return abs(s.point[2]) <= tol and abs(s.normal[2] - 1.0) <= tol


def planned_cop(log: Mapping[str, np.ndarray], soles: Mapping[str, tuple], weight: float) -> np.ndarray:
    """The WB-MPC's planned centre of pressure of each sole (n, 2, 3) [m], world: its applied wrench (`wb_wrenches`)
    on the contact plane (`contact_planes`, `cop_on_plane`); nan where the normal force is under `COP_WEIGHT_SHARE`
    of the robot's `weight` [N]. The wrench is taken about the measured sole origin (the WB-MPC's own sole, from its
    state, lies within millimetres of it and is not logged)."""
    force, moment = wb_wrenches(log)
    point, normal = contact_planes(log, soles)
    return cop_on_plane(force, moment, np.asarray(log["foot_pose_pos"], dtype=float), point, normal,
                        COP_WEIGHT_SHARE * weight)


def in_sole_frame(log: Mapping[str, np.ndarray], points: np.ndarray) -> np.ndarray:
    """World points (n, 2, 3) [m] of each foot in its measured sole frame (x forward, y left, z out of the sole):
    R^T (p - o), with o, R of ``foot_pose_pos`` and ``foot_pose_rot``; nan stays nan."""
    rel = np.asarray(points, dtype=float) - np.asarray(log["foot_pose_pos"], dtype=float)
    return np.einsum("nfji,nfj->nfi", np.asarray(log["foot_pose_rot"], dtype=float), rel)
