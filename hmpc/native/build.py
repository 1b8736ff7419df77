"""Generated C for CasADi Functions: write, compile, cache by content hash, load back.

`compile_functions` writes the C of a set of Functions with CasADi's CodeGenerator,
compiles it with the system C compiler into a shared library and loads each
function back with `casadi.external`. The library lives in a cache folder named by
the SHA-256 of the generated source, the compiler command and the CasADi version,
so a second process that asks for the same functions compiles nothing. Writes are
atomic (temporary name, then rename), so concurrent processes may share the cache.
A source over `LARGE_SOURCE` with several functions compiles as translation units of about
equal work, one compiler a core, linked into the one library (the WB-MPC's DDP functions on
2 cores: 26 -> 15 s); the cache key stays that of the whole source.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

DEFAULT_FLAGS = ("-O2", "-fPIC", "-shared", "-march=native")
LARGE_SOURCE = 1_000_000  # bytes: above this gcc's -O2 takes minutes on long straight-line functions
# ... so large sources compile at -O1 without the dominator passes, where gcc -O1 spends most of its time
# on functions with many output tests (the WB-MPC linearization with dense Jacobians: 134 s -> 50 s of CPU;
# with sparse ones, as now, about 18 s either way; -O2: more than 6 minutes). See codegen/Makefile.in.
LARGE_SOURCE_LEVEL = ("-O1", "-fno-tree-dominator-opts")


def cache_root() -> Path:
    """$HMPC_CACHE, else $XDG_CACHE_HOME/hmpc, else ~/.cache/hmpc."""
    if os.environ.get("HMPC_CACHE"):
        return Path(os.environ["HMPC_CACHE"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "hmpc"


def compiler() -> str:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    raise RuntimeError("no C compiler found (set CC)")


def c_sources() -> Path:
    """The folder of our hand-written C (the DDP) and the deployment tree's templates: the top-level
    `codegen` package, installed beside `hmpc`."""
    from importlib import resources

    return Path(str(resources.files("codegen")))


def machine_tag() -> str:
    """What the compiled code depends on beyond its source (flags include -march=native)."""
    import platform

    model = ""
    try:
        model = next((ln for ln in Path("/proc/cpuinfo").read_text().splitlines() if ln.startswith("model name")), "")
    except OSError:
        pass
    return f"{platform.machine()} {model}"


@dataclass
class CompiledLibrary:
    """Compiled functions by name, where they live, and how long the compile took [s] (0: cache)."""

    functions: dict[str, ca.Function]
    library: Path
    source: Path
    compile_s: float


def generate_source(functions: list[ca.Function], name: str) -> str:
    """The C source of `functions` in one translation unit."""
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_real": "double", "casadi_int": "long long int"})
    for fn in functions:
        gen.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        gen.generate(tmp + os.sep)
        return Path(tmp, f"{name}.c").read_text()


def compile_functions(functions: list[ca.Function], name: str, flags: tuple[str, ...] = DEFAULT_FLAGS,
                      cache: Path | None = None) -> CompiledLibrary:
    """Compile (or fetch from the cache) and load `functions`; see the module docstring."""
    source = generate_source(functions, name)
    parts = None
    if len(source) > LARGE_SOURCE:
        flags = tuple(g for f in flags for g in (LARGE_SOURCE_LEVEL if f.startswith("-O") else (f,)))
        groups = balanced_groups(functions, os.cpu_count() or 1)
        if len(groups) > 1:
            def parts() -> list[str]:
                return [generate_source(group, f"{name}_part{i}") for i, group in enumerate(groups)]
    library, elapsed = compile_source(source, name, flags, cache, key=(ca.__version__,), parts=parts)
    loaded = {fn.name(): ca.external(fn.name(), str(library)) for fn in functions}
    return CompiledLibrary(loaded, library, library.with_name(f"{name}.c"), elapsed)


def balanced_groups(functions: list[ca.Function], n: int) -> list[list[ca.Function]]:
    """`functions` in at most n groups of about equal work for the compiler (their instruction counts), the
    largest first, each to the lightest group so far; no empty group."""
    loads: list[list] = [[0, []] for _ in range(max(1, min(n, len(functions))))]
    for fn in sorted(functions, key=lambda f: -f.n_instructions()):
        lightest = min(loads, key=lambda g: g[0])
        lightest[0] += fn.n_instructions()
        lightest[1].append(fn)
    return [group for _, group in loads]


def _run_all(commands: list[list[str]], what: list[Path]) -> None:
    """Run the compiler commands side by side; RuntimeError naming the first that failed."""
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands]
    errors = [(p.communicate()[1], p.returncode) for p in procs]
    for path, (stderr, code) in zip(what, errors):
        if code != 0:
            raise RuntimeError(f"compiling {path} failed: {stderr.strip()[:2000]}")


def compile_source(source: str, name: str, flags: tuple[str, ...] = DEFAULT_FLAGS, cache: Path | None = None,
                   key: tuple[str, ...] = (), libraries: tuple[str, ...] = ("-lm",),
                   parts: Callable[[], list[str]] | None = None) -> tuple[Path, float]:
    """The C `source` compiled (or fetched from the cache) into the shared library lib`name`.so, linked with
    `libraries`; cached by the SHA-256 of the source, the compiler, `flags`, `key` (what else the library depends
    on), the libraries beyond -lm and the machine. (The library's path, the compile time [s], 0 from the cache.)
    `parts`, if given, makes the translation units that together hold what `source` holds (the same functions,
    the same code: `compile_functions`' groups): compiled side by side, one compiler a core, then linked."""
    cc = compiler()
    extra = [lib for lib in libraries if lib != "-lm"]
    digest = hashlib.sha256("\n".join([source, cc, *flags, *key, *extra, machine_tag()]).encode()).hexdigest()[:20]
    folder = (cache or cache_root()) / "codegen" / f"{name}-{digest}"
    library = folder / f"lib{name}.so"
    elapsed = 0.0
    if not library.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        src, tmp_src = folder / f"{name}.c", folder / f".{name}.{os.getpid()}.c"
        tmp_src.write_text(source)
        os.replace(tmp_src, src)  # whole: another process may be compiling it
        tmp_lib = folder / f".lib{name}.{os.getpid()}.so"
        start = time.perf_counter()
        inputs = [src]
        if parts is not None:
            part_sources = parts()
            inputs = [folder / f".{name}_part{i}.{os.getpid()}.c" for i in range(len(part_sources))]  # a process's own
            for path, text in zip(inputs, part_sources):
                path.write_text(text)
            objects = [path.with_suffix(".o") for path in inputs]
            object_flags = [f for f in flags if f != "-shared"]
            _run_all([[cc, *object_flags, "-c", str(c), "-o", str(o)] for c, o in zip(inputs, objects)], inputs)
            inputs = objects
        _run_all([[cc, *flags, *map(str, inputs), "-o", str(tmp_lib), *libraries]], [src])
        elapsed = time.perf_counter() - start
        if parts is not None:  # the parts are `source` again, which stays beside the library
            for path in (*inputs, *(path.with_suffix(".c") for path in inputs)):
                path.unlink()
        os.replace(tmp_lib, library)
    return library, elapsed


class CFunction:
    """A generated CasADi function called directly through ctypes.

    Inputs are numpy arrays holding the dense input in column-major order (so an
    (n, k) C-ordered array passes a k x n CasADi matrix without a copy); outputs come
    back dense, shaped like the CasADi outputs (arrays of their own). With `release_gil` (the
    default) ctypes releases the GIL during the call, so calls on several threads run in
    parallel; without, a call of a few microseconds does not hand the GIL to a busy thread and
    then wait up to a switch interval (5 ms) to take it back. Each thread calls through buffers
    of its own, bound once (their addresses looked up once: numpy takes a microsecond and a half
    for each), which makes an instance safe to share between threads.
    """

    def __init__(self, library: Path, fn: ca.Function, release_gil: bool = True):
        import ctypes

        self._lib = (ctypes.CDLL if release_gil else ctypes.PyDLL)(str(library))
        name = fn.name()
        self._fn = getattr(self._lib, name)
        self._fn.restype = ctypes.c_int
        sz_arg, sz_res, sz_iw, sz_w = (ctypes.c_longlong() for _ in range(4))
        work = getattr(self._lib, f"{name}_work")
        work(ctypes.byref(sz_arg), ctypes.byref(sz_res), ctypes.byref(sz_iw), ctypes.byref(sz_w))
        self._sizes = (sz_arg.value, sz_res.value, sz_iw.value, sz_w.value)
        self.name = name
        self.n_in, self.n_out = fn.n_in(), fn.n_out()
        self._in = [fn.sparsity_in(i) for i in range(self.n_in)]
        self._out = [fn.sparsity_out(i) for i in range(self.n_out)]
        for i, sp in enumerate(self._in):
            if not sp.is_dense():
                raise ValueError(f"{name}: input {i} is sparse; only dense inputs are supported")
        self._out_dense = [sp.is_dense() for sp in self._out]
        self._out_index = [None if d else (np.array(sp.row()), np.array(sp.get_col()))
                           for d, sp in zip(self._out_dense, self._out)]
        self._nnz_in = [sp.nnz() for sp in self._in]
        self._out_shapes = [(sp.size1(), sp.size2()) for sp in self._out]  # CasADi's getters take a microsecond
        edges = np.cumsum([0, *(sp.nnz() for sp in self._out)]).astype(int)
        self._out_ranges = list(zip(edges[:-1].tolist(), edges[1:].tolist()))
        self._out_offsets = (8 * edges[:-1]).tolist()
        n_arg, n_res, n_iw, n_w = self._sizes
        self._iw_offset = 8 * int(edges[-1])  # casadi_int is 64-bit: iw's entries take a double's 8 bytes each
        self._w_offset = self._iw_offset + 8 * max(n_iw, 1)
        self._space = int(edges[-1]) + max(n_iw, 1) + max(n_w, 1)
        starts = np.cumsum([0, *self._nnz_in]).astype(int).tolist()
        self._in_ranges = list(zip(starts[:-1], starts[1:]))  # each input's entries in the input buffer
        self._n_in_total = starts[-1]
        self._arg_type, self._res_type = ctypes.c_void_p * max(n_arg, 1), ctypes.c_void_p * max(n_res, 1)
        self._fn.argtypes = [self._arg_type, self._res_type, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        self._threads = threading.local()

    def _buffers(self) -> tuple:
        """This thread's input buffer, output and work space, and the C call's argument arrays pointing into them."""
        import ctypes

        inputs, space = np.empty(max(self._n_in_total, 1)), np.empty(self._space)
        base, out = inputs.ctypes.data, space.ctypes.data
        arg = self._arg_type(*[base + 8 * a for a, _ in self._in_ranges])
        res = self._res_type(*[out + offset for offset in self._out_offsets])
        bound = (inputs, space, arg, res, ctypes.c_void_p(out + self._iw_offset), ctypes.c_void_p(out + self._w_offset))
        self._threads.bound = bound
        return bound

    def __call__(self, *args) -> list[np.ndarray]:
        if len(args) != self.n_in:
            raise TypeError(f"{self.name} takes {self.n_in} inputs, got {len(args)}")
        bound = getattr(self._threads, "bound", None) or self._buffers()
        inputs, space, arg, res, iw, w = bound
        for i, (a, (lo, hi)) in enumerate(zip(args, self._in_ranges)):
            flat = np.asarray(a, dtype=np.float64).reshape(-1)  # C order: the bytes CasADi reads
            if flat.size != hi - lo:
                raise ValueError(f"{self.name}: input {i} needs {hi - lo} numbers, got {flat.size}")
            inputs[lo:hi] = flat
        status = self._fn(arg, res, iw, w, 0)
        if status != 0:
            raise RuntimeError(f"{self.name} returned status {status}")
        return [self._dense(space[a:b].copy(), shape, idx) for (a, b), shape, idx in zip(self._out_ranges,
                                                                                         self._out_shapes,
                                                                                         self._out_index)]

    @staticmethod
    def _dense(values: np.ndarray, shape: tuple[int, int], index) -> np.ndarray:
        if index is None:
            return values.reshape(shape[1], shape[0]).T if shape[1] > 1 else values.reshape(shape)
        out = np.zeros(shape)
        out[index[0], index[1]] = values
        return out


class BoundCall:
    """One generated function of `library` called on fixed buffers: the addresses of the `inputs` and `outputs`
    (contiguous float64 arrays, dense, column-major like CFunction's) and the work arrays are bound once, so a
    call is the C function plus one ctypes call (about a microsecond). `point` re-points an input at another
    buffer (e.g. one row of a larger array) without a copy; the caller keeps that buffer alive. With
    `release_gil` False (PyDLL) a call of microseconds keeps the GIL (see CFunction)."""

    def __init__(self, library: Path, name: str, inputs: list[np.ndarray], outputs: list[np.ndarray],
                 release_gil: bool = False):
        import ctypes as ct

        lib = (ct.CDLL if release_gil else ct.PyDLL)(str(library))
        self._fn = getattr(lib, name)
        self._fn.restype = ct.c_int
        sizes = [ct.c_longlong() for _ in range(4)]
        getattr(lib, f"{name}_work")(*(ct.byref(v) for v in sizes))
        n_arg, n_res, n_iw, n_w = (max(int(v.value), 1) for v in sizes)
        for a in [*inputs, *outputs]:
            if a.dtype != np.float64 or not (a.flags.c_contiguous or a.flags.f_contiguous):
                raise ValueError(f"{name}: bound buffers must be contiguous float64 arrays")
        self._keep = [*inputs, *outputs, np.empty(n_iw, dtype=np.int64), np.empty(n_w)]
        self.arg = (ct.c_void_p * n_arg)(*[a.ctypes.data for a in inputs])
        self.res = (ct.c_void_p * n_res)(*[o.ctypes.data for o in outputs])
        self._iw, self._w = ct.c_void_p(self._keep[-2].ctypes.data), ct.c_void_p(self._keep[-1].ctypes.data)
        self.name = name

    def point(self, i: int, address: int) -> None:
        """Input i reads from `address` (a float64 buffer of its size) from now on."""
        self.arg[i] = address

    def __call__(self) -> int:
        """Evaluate; the status (0: success)."""
        return self._fn(self.arg, self.res, self._iw, self._w, 0)


class BatchFunction:
    """Evaluate a one-sample CasADi Function on many samples through compiled C.

    Inputs are arrays (n, k) (one row per sample, each a column vector of the function);
    outputs come back as (n, r) for vector outputs and (n, r, c) for matrix outputs.
    The function is compiled as `fn.map(batch)` (cached like every generated library);
    samples go through in batches, the last one padded.
    """

    def __init__(self, fn: ca.Function, batch: int = 1000, name: str | None = None, release_gil: bool = True):
        mapped = fn.map(batch)
        lib = compile_functions([mapped], name or f"batch_{fn.name()}")
        self.compile_s = lib.compile_s
        self.call = CFunction(lib.library, mapped, release_gil)
        self.batch = batch
        self.shapes = [(fn.size1_out(i), fn.size2_out(i)) for i in range(fn.n_out())]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        n = len(args[0])
        b = self.batch
        if n == b:  # one call, no padding: the outputs are the call's own arrays, rearranged (C-contiguous)
            return [_samples(dense, b, r, c) for dense, (r, c) in zip(self.call(*args), self.shapes)]
        outs = [np.empty((n, r, c)) for r, c in self.shapes]
        for start in range(0, n, b):
            stop = min(start + b, n)
            chunk = [a[start:stop] if stop - start == b else _pad(a[start:stop], b) for a in args]
            for out, dense, (r, c) in zip(outs, self.call(*chunk), self.shapes):
                # dense is (r, c*b): sample j is columns j*c .. j*c+c-1
                out[start:stop] = dense.T.reshape(b, c, r).swapaxes(1, 2)[: stop - start]
        return [o[..., 0] if c == 1 else o for o, (r, c) in zip(outs, self.shapes)]


def _samples(dense: np.ndarray, b: int, r: int, c: int) -> np.ndarray:
    """The (b, r) or (b, r, c) samples of a mapped output (r, c*b), as `BatchFunction` returns them."""
    if c == 1:
        return np.ascontiguousarray(dense.T)  # dense is the transpose of a C-ordered (b, r): no copy
    return np.ascontiguousarray(dense.T.reshape(b, c, r).swapaxes(1, 2))


def _pad(a: np.ndarray, rows: int) -> np.ndarray:
    return np.concatenate([a, np.repeat(a[-1:], rows - len(a), axis=0)])
