"""examples/dance_from_python.py as a user runs it: five seconds of the built-in dance scripted from
Python, its CoM and ZMP drawn from the result in memory."""

from __future__ import annotations

import os
import re
import struct
import subprocess
import sys

import pytest
from conftest import REPO


@pytest.mark.slow
def test_dance_from_python_draws_com_and_zmp_of_a_run_that_did_not_fall(tmp_path):
    folder = tmp_path / "figures"
    proc = subprocess.run([sys.executable, str(REPO / "examples" / "dance_from_python.py"), str(folder)],
                          capture_output=True, text=True, timeout=1800, cwd=tmp_path,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, proc.stderr
    head = (folder / "com_zmp.png").read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and struct.unpack(">II", head[16:24]) == (990, 660)  # 9 x 6 in at 110 dpi
    assert (folder / "com_zmp.png").stat().st_size > 30_000  # curves drawn, not an empty frame
    found = re.match(r"no fall: danced (\S+) s, CoM RMS error (\S+) m, ZMP in support (\S+)%", proc.stdout)
    assert found, proc.stdout
    assert float(found[1]) == pytest.approx(5.0) and float(found[2]) < 0.05 and float(found[3]) > 90.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures"]  # no run folder written
