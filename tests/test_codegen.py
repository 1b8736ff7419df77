"""Generated C: compiled once per content hash, loaded back equal to the SX functions."""

from __future__ import annotations

import ctypes
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hmpc.native import build
from hmpc.native.build import BatchFunction, CFunction, compile_functions


def _functions():
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2, 2)
    f = ca.Function("f", [x, y], [ca.sin(x) * ca.sum1(x), ca.mtimes(y, y.T) + x[0]], ["x", "y"], ["a", "b"])
    g = ca.Function("g", [x], [ca.jacobian(ca.exp(x[0]) * x, x)], ["x"], ["J"])  # a sparse output
    return f, g


def test_compiled_equals_sx_and_is_cached(tmp_path):
    f, g = _functions()
    first = compile_functions([f, g], "unit", cache=tmp_path)
    assert first.compile_s > 0.0
    again = compile_functions([f, g], "unit", cache=tmp_path)
    assert again.compile_s == 0.0 and again.library == first.library
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, y = rng.normal(size=3), rng.normal(size=(2, 2))
        for fn in (first.functions["f"], CFunction(first.library, f)):
            a, b = fn(x, y.T.ravel()) if isinstance(fn, CFunction) else fn(x, y)
            assert np.max(np.abs(np.array(a).ravel() - np.array(f(x, y)[0]).ravel())) <= 1e-12
            assert np.max(np.abs(np.array(b) - np.array(f(x, y)[1]))) <= 1e-12
        (jac,) = CFunction(first.library, g)(x)
        assert np.max(np.abs(jac - np.array(g(x)))) <= 1e-12


def test_a_large_source_compiles_in_parts_to_the_same_functions(tmp_path, monkeypatch):
    """Above LARGE_SOURCE the functions compile in groups of about equal work (instruction counts), one compiler a
    core, linked into one library: its functions compute bit for bit what one translation unit's do, and only the
    library and the whole source stay in its folder."""
    f, g = _functions()
    flags = ("-O1", "-fPIC", "-shared", "-ffp-contract=off")
    whole = compile_functions([f, g], "whole", flags, cache=tmp_path)
    monkeypatch.setattr(build, "LARGE_SOURCE", 0)
    monkeypatch.setattr(build.os, "cpu_count", lambda: 2)
    assert [[fn.name() for fn in group] for group in build.balanced_groups([g, f], 2)] == [["f"], ["g"]]
    parts = compile_functions([f, g], "parts", flags, cache=tmp_path)
    assert parts.compile_s > 0.0 and sorted(p.name for p in parts.library.parent.iterdir()) == ["libparts.so",
                                                                                                "parts.c"]
    two = ctypes.CDLL(str(parts.library))  # each translation unit's own symbols
    assert two.parts_part0_casadi_int_size() == two.parts_part1_casadi_int_size() == 8
    rng = np.random.default_rng(2)
    for _ in range(5):
        x, y = rng.normal(size=3), rng.normal(size=(2, 2)).ravel()
        for fn, args in ((f, (x, y)), (g, (x,))):
            for a, b in zip(CFunction(whole.library, fn)(*args), CFunction(parts.library, fn)(*args)):
                assert np.array_equal(a, b)


def test_processes_compiling_one_library_in_parts_at_once_both_load_it(tmp_path):
    """Two processes that compile the same parted library into one cache at the same time (a study's workers on
    an empty cache) each write parts of their own, and both load the library."""
    here = Path(__file__).parent
    script = (
        f"import sys; sys.path.insert(0, {str(here)!r}); from pathlib import Path; "
        "from test_codegen import _functions; from hmpc.native import build; "
        "build.LARGE_SOURCE = 0; build.os.cpu_count = lambda: 2; "
        f"lib = build.compile_functions(list(_functions()), 'race', cache=Path({str(tmp_path)!r})); "
        "print(lib.functions['f'](1.0, 2.0)[0])"
    )
    runs = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True) for _ in range(2)]
    outs = [r.communicate() for r in runs]
    assert [r.returncode for r in runs] == [0, 0], outs
    (folder,) = (tmp_path / "codegen").iterdir()
    assert sorted(p.name for p in folder.iterdir()) == ["librace.so", "race.c"]


def test_a_second_process_compiles_nothing(tmp_path):
    here = Path(__file__).parent
    script = (
        f"import sys; sys.path.insert(0, {str(here)!r}); from pathlib import Path; "
        "from test_codegen import _functions; from hmpc.native.build import compile_functions; "
        f"print(compile_functions(list(_functions()), 'unit2', cache=Path({str(tmp_path)!r})).compile_s)"
    )
    times = [float(subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
                   .stdout.split()[-1]) for _ in range(2)]
    assert times[0] > 0.0 and times[1] == 0.0


@pytest.mark.parametrize("release_gil", [True, False])
def test_batch_function_matches_per_sample(tmp_path, monkeypatch, release_gil):
    monkeypatch.setenv("HMPC_CACHE", str(tmp_path))
    f, _ = _functions()
    x = ca.SX.sym("x", 3)
    h = ca.Function("h", [x], [ca.sin(x), ca.mtimes(x, x.T)])
    batch = BatchFunction(h, batch=8, release_gil=release_gil)
    xs = np.random.default_rng(1).normal(size=(21, 3))  # not a multiple of the batch
    vec, mat = batch(xs)
    assert vec.shape == (21, 3) and mat.shape == (21, 3, 3)
    for i in range(21):
        assert vec[i] == pytest.approx(np.sin(xs[i]), abs=1e-15)
        assert mat[i] == pytest.approx(np.outer(xs[i], xs[i]), abs=1e-15)


def test_compile_errors_are_reported(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "false")  # a "compiler" that always fails
    f, _ = _functions()
    with pytest.raises(RuntimeError, match="failed"):
        compile_functions([f], "broken", cache=tmp_path)
