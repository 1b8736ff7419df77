"""`hmpc reproduce --robots`: every robot and sequence danced, as one table (OUT/robots/README.md, table.json).

The robots: humanoid32; Choreonoid's SR1, imported from ../shared/reference/choreonoid/SR1/SR1.body where that
file is present; Unitree's G1, imported from example-robot-data's URDF where that package is installed (the
`robots` extra). Imports are written into a temporary folder and the runs' logs are not kept: nothing converted
from ../shared is written under OUT, only each run's figures (robot, sequence, tempo, fell, CoM RMS, ZMP in
support, |L| peaks). Each run dances in simulation mode on the defaults.
"""

from __future__ import annotations

import json
import sys
import tempfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from hmpc import choreography
from hmpc.fmt import number
from hmpc.loop.dance import dance
from hmpc.robot.model import Robot

SHARED = Path(__file__).resolve().parents[3] / "shared" / "reference" / "choreonoid"
G1_URDF = "g1_description/urdf/g1_29dof_rev_1_0.urdf"
OURS = Path(__file__).resolve().parents[2] / "tests" / "data" / "choreo"


@dataclass(frozen=True)
class Case:
    """One run of the table: a robot (a key of `robots`), a sequence (built-in name or path) and a tempo."""

    robot: str
    sequence: str
    tempo: float = 1.0


def cases() -> list[Case]:
    """The runs of the table, those whose inputs are absent included (`robots` drops them)."""
    motion = SHARED / "motion"
    out = [Case("humanoid32", "dance")]
    out += [Case("humanoid32", str(motion / f"{n}.pseq")) for n in ("mikumiku_intro", "mikumiku_1a", "boxstep")]
    out += [Case("humanoid32", str(OURS / f"{n}.yaml"))
            for n in ("toe_step", "heel_touch", "moonwalk", "inclined_step", "spin")]
    out += [Case("SR1", str(SHARED / "SR1" / "SR1WalkPattern2.pseq")), Case("SR1", "part1"),
            Case("SR1", "dance"), Case("G1", "part1"), Case("G1", "dance")]
    return out


def robots(folder: Path) -> dict[str, Robot]:
    """The table's robots that this machine has: humanoid32, and SR1 and G1 imported into `folder`."""
    from hmpc.robot.body_import import import_body
    from hmpc.robot.urdf_import import import_urdf

    out = {"humanoid32": Robot.load(None)}
    body = SHARED / "SR1" / "SR1.body"
    if body.is_file():
        out["SR1"] = Robot.load(import_body(body, folder / "SR1.xml").out)
    try:
        urdf = Path(metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots")) / G1_URDF
    except metadata.PackageNotFoundError:
        urdf = None
    if urdf is not None and urdf.is_file():
        out["G1"] = Robot.load(import_urdf(urdf, folder / "G1.xml").out)
    return out


def robots_table(out: Path, progress: bool = True, seconds: float | None = None) -> list[dict]:
    """Dance every case whose robot and sequence this machine has (`seconds`: only the first seconds of each) and
    write OUT/table.json and OUT/README.md; returns the rows."""
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="hmpc_robots_") as tmp:
        have = robots(Path(tmp))
        for case in cases():
            if case.robot not in have or ("/" in case.sequence and not Path(case.sequence).is_file()):
                continue
            robot = have[case.robot]
            choreo = choreography.load(case.sequence, robot).at_tempo(case.tempo)
            if progress:
                print(f"hmpc reproduce: {case.robot} dancing {choreo.name} at tempo {case.tempo:g}", file=sys.stderr,
                      flush=True)
            s = dance(robot, choreo, Path(tmp) / "run", duration=seconds, progress=False).summary
            rows.append({"robot": case.robot, "sequence": choreo.name, "tempo": case.tempo, "fell": s["fell"],
                         "fall": s["fall"], "sim_time": s["sim_time"], "duration": choreo.duration,
                         "com_rms_err": s["com_rms_err"], "zmp_in_support": s["zmp_in_support"],
                         "L_peak": s["L_peak"]})
    (out / "table.json").write_text(json.dumps(rows, indent=2))
    (out / "README.md").write_text("# Robots and sequences\n\n" + __doc__.split("\n\n", 1)[1] + "\n" +
                                   table_markdown(rows) + "\n")
    return rows


def table_markdown(rows: list[dict]) -> str:
    """The rows as a markdown table."""
    lines = ["| robot | sequence | tempo | danced | CoM RMS [m] | ZMP in support | |L| peak ref / CD / WB / measured "
             "[kg m²/s] |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        peak = r["L_peak"]
        danced = f"fell at {r['sim_time']:.1f} of {r['duration']:.1f} s" if r["fell"] else \
            f"to the end ({r['sim_time']:.1f} s)"
        lines.append(f"| {r['robot']} | {r['sequence']} | {r['tempo']:g} | {danced} | {number(r['com_rms_err'], 3)} | "
                     f"{number(100 * (r['zmp_in_support'] or 0), 1)} % | {number(peak['reference'], 1)} / "
                     f"{number(peak['cd'], 1)} / {number(peak['wb'], 1)} / {number(peak['measured'], 1)} |")
    return "\n".join(lines)
