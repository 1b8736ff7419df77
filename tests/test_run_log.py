"""`RunRecorder`: the control loop's rows land in its arrays unchanged, across the doubling of its capacity."""

from __future__ import annotations

import numpy as np

from hmpc.loop.run_log import RunRecorder
from hmpc.robot.state import RobotState


def test_records_come_back_as_given_after_the_arrays_double():
    rng = np.random.default_rng(2)
    n_dof, rows = 5, 11
    rec, given, plans = RunRecorder(capacity=4), [], [object(), object()]  # 4 -> 8 -> 16 rows
    for i in range(rows):
        state = RobotState(rng.normal(size=3), rng.normal(size=4), rng.normal(size=n_dof), rng.normal(size=3),
                           rng.normal(size=3), rng.normal(size=n_dof))
        row = dict(t=0.001 * i, state=state, tau=rng.normal(size=n_dof), saturated=bool(i % 3 == 0),
                   forces=rng.normal(size=(2, 3)), cops=np.where(i % 4, rng.normal(size=(2, 3)), np.nan),
                   wb_x=rng.normal(size=7), wb_u=rng.normal(size=6), r_bar=rng.normal(size=(3, 3)),
                   plan=plans[i >= 6])
        rec.record(**row)
        given.append(row)
    out = rec.arrays()
    assert len(rec) == rows and set(out) == set(RunRecorder.COLUMNS) and rec.plans == plans
    expected = {"t": [r["t"] for r in given], "saturated": [r["saturated"] for r in given],
                "cd_plan": [int(r["plan"] is plans[1]) for r in given]}
    for name, attr in (("base_pos", "pos"), ("base_quat", "quat"), ("theta", "theta"), ("base_vel", "vel"),
                       ("base_omega", "omega"), ("dtheta", "dtheta")):
        expected[name] = [getattr(r["state"], attr) for r in given]
    for name, key in (("tau", "tau"), ("foot_force", "forces"), ("foot_cop", "cops"), ("wb_x", "wb_x"),
                      ("wb_u", "wb_u"), ("wb_r_bar", "r_bar")):
        expected[name] = [r[key] for r in given]
    for name, values in expected.items():
        assert np.array_equal(out[name], np.array(values, dtype=float), equal_nan=True), name
    out["t"][0] = 99.0  # copies: the recorder keeps its rows
    assert rec.arrays()["t"][0] == 0.0
