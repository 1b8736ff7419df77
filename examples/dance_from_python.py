"""Five seconds of the built-in dance scripted from Python, and its CoM and ZMP plotted from the result in memory
(no run folder is written): x and y [m] of the measured CoM, the reference CoM and the measured ZMP over time [s].

    python examples/dance_from_python.py [FOLDER]    # writes FOLDER/com_zmp.png (default: a new temporary folder)
"""

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from hmpc import choreography  # noqa: E402
from hmpc.loop.dance import dance  # noqa: E402
from hmpc.robot import Robot  # noqa: E402

robot = Robot.load()  # humanoid32
result = dance(robot, choreography.load(None, robot), duration=5.0, progress=False)
s = result.signals  # the derived signals at 1 kHz, float64, keyed as in hmpc.loop.log_schema
fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 6), layout="constrained")
for i, ax in enumerate(axes):
    ax.plot(s.t, s["ref_com"][:, i], "k--", lw=1, label="reference CoM")
    ax.plot(s.t, s["com"][:, i], lw=1.5, label="CoM")
    ax.plot(s.t, s["zmp"][:, i], lw=0.8, label="ZMP")
    ax.set(ylabel=f"{'xy'[i]} [m] (world)")
fig.suptitle(f"{result.summary['choreography']} on {robot.name}: the first 5 s")
axes[0].legend(loc="upper right")
axes[1].set(xlabel="time [s]")
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="hmpc_dance_"))
out.mkdir(parents=True, exist_ok=True)
fig.savefig(out / "com_zmp.png", dpi=110)
summary = result.summary
print(f"{summary['fall'] or 'no fall'}: danced {summary['sim_time']:.2f} s, CoM RMS error "
      f"{summary['com_rms_err']:.4f} m, ZMP in support {summary['zmp_in_support']:.1%}; wrote {out / 'com_zmp.png'}")
