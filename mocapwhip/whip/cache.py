"""Compiled whip integrators, cached on disk and in memory.

The integrator functions of :mod:`mocapwhip.whip.model` (a step, a chunk of steps, the
initial acceleration and the dense output) are generated to C by CasADi's ``CodeGenerator``,
compiled with the system C compiler (``$CC``, default ``gcc``) together with the package's
``driver.c`` (the step control and the output sampling, calling the generated step and dense
output in a loop: :meth:`Integrator.steps`, :meth:`Integrator.sample`) into a shared library
and loaded with ``casadi.external`` and ``ctypes``. Libraries live in :func:`cache_dir`
(``whip`` under ``platformdirs.user_cache_dir("mocapwhip")``, or under
``$MOCAPWHIP_CACHE_DIR`` when that is set), named by a hash of the model structure (N,
lengths, masses, inertias, gravity), the scheme, the chunk length, the compiler flags, the
CasADi version and the text of ``driver.c`` and ``driver_common.h``. :func:`cache_dir` is the
one place that decides where compiled code of the package is cached; other packages pass it
the name of their own sub-folder (e.g. ``cache_dir("numba")``).
Only the first call with a new structure pays for the build; concurrent builders are safe
(build in a temporary folder, then an atomic rename).

If compilation fails (no compiler, ...), the same functions run in CasADi's virtual machine
(slower, same results) and :attr:`Integrator.compiled` is ``False``. Nothing is built at import.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..cachedir import cache_dir
from . import model
from .params import WhipParams

__all__ = ["Integrator", "CFunction", "Workspace", "Sensitivity", "get_integrator",
           "get_sensitivity", "cache_dir", "CHUNK_STEPS", "SHORT_CHUNK_STEPS", "DENSE_BATCH",
           "DENSE_BATCHES", "SENS_CHUNK_STEPS"]

#: Steps per call of the compiled roll-out (longer runs call it repeatedly).
CHUNK_STEPS = 128
#: Steps per call of the compiled roll-out where the step is refined.
SHORT_CHUNK_STEPS = 16
#: Output times per call of the compiled dense output.
DENSE_BATCH = 256
#: Dense-output batches a :class:`Workspace` holds (the outputs are sampled this many at once).
DENSE_BATCHES = 8
#: Steps per call of the compiled roll-out with sensitivities.
SENS_CHUNK_STEPS = 16
_CFLAGS = ("-O2", "-fPIC", "-shared")
#: The hand-written C compiled into every integrator library (step control, output sampling).
DRIVER_SOURCE = Path(__file__).with_name("driver.c")
#: The hand-written C compiled into every reverse-mode library (the backward pass's loops).
ADJOINT_SOURCE = Path(__file__).with_name("adjoint.c")
#: What both include (part of both libraries' keys).
DRIVER_HEADER = Path(__file__).with_name("driver_common.h")
#: Status codes of the driver's functions.
_DRIVER_ERRORS = {-1: "could not allocate its work memory",
                  -2: "a generated function returned an error"}
_lock = threading.Lock()
_memory: dict[str, Integrator | Sensitivity] = {}


class CFunction:
    """A CasADi-generated C function in a shared library, called through ``ctypes``.

    ``fun(args, results)`` evaluates the function on float64 numpy arrays in place: ``args`` and
    ``results`` are sequences of contiguous arrays whose memory holds each (dense) input and
    output in column-major order (so a C-ordered ``(n, m)`` array is an ``(m, n)`` CasADi
    matrix). No copies are made, and the call releases the GIL, so threads run in parallel.
    """

    def __init__(self, library: Path, name: str, sizes_in: list[int],
                 sizes_out: list[int]) -> None:
        self._lib = ctypes.CDLL(str(library))
        self.name = name
        self.sizes_in = sizes_in
        self.sizes_out = sizes_out
        work = getattr(self._lib, f"{name}_work")
        work.restype = ctypes.c_int
        sz = [ctypes.c_longlong() for _ in range(4)]
        if work(*[ctypes.byref(v) for v in sz]) != 0:
            raise RuntimeError(f"{name}_work failed")
        self._sz_arg, self._sz_res, self._sz_iw, self._sz_w = (int(v.value) for v in sz)
        size_fun = getattr(self._lib, f"{library.stem}_casadi_int_size", None)
        if size_fun is not None and int(size_fun()) != ctypes.sizeof(ctypes.c_longlong):
            raise RuntimeError("unexpected casadi_int size in the compiled library")
        self._local = threading.local()
        self._fun = getattr(self._lib, name)
        self._fun.restype = ctypes.c_int
        self._fun.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_void_p),
                              ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]

    def __call__(self, args: list[NDArray[np.float64]],
                 results: list[NDArray[np.float64]]) -> None:
        self.bind(args, results)()

    def bind(self, args: list[NDArray[np.float64]],
             results: list[NDArray[np.float64]]) -> Callable[[], None]:
        """A call of the function on these arrays, checked once: calling it again evaluates the
        function on the arrays' current contents (for loops that refill the same buffers). The
        callable uses this thread's work arrays: call it from this thread only."""
        for arr, size in zip(args, self.sizes_in, strict=True):
            if arr.dtype != np.float64 or not arr.flags.c_contiguous or arr.size != size:
                raise ValueError(f"{self.name}: bad input array (need {size} contiguous float64)")
        for arr, size in zip(results, self.sizes_out, strict=True):
            if (arr.dtype != np.float64 or not arr.flags.c_contiguous or arr.size != size
                    or not arr.flags.writeable):
                raise ValueError(f"{self.name}: bad output array (need {size} contiguous float64)")
        arg = (ctypes.c_void_p * max(self._sz_arg, 1))()
        res = (ctypes.c_void_p * max(self._sz_res, 1))()
        for i, arr in enumerate(args):
            arg[i] = arr.__array_interface__["data"][0]
        for i, arr in enumerate(results):
            res[i] = arr.__array_interface__["data"][0]
        work = getattr(self._local, "work", None)
        if work is None:  # per-thread work arrays, so that threads can call in parallel
            work = (np.zeros(max(self._sz_iw, 1), dtype=np.int64),
                    np.zeros(max(self._sz_w, 1), dtype=np.float64))
            self._local.work = work
        iw, w = (a.__array_interface__["data"][0] for a in work)
        fun, name = self._fun, self.name

        def call(_keep=(args, results, work)) -> None:  # the arrays outlive the binding
            status = fun(arg, res, iw, w, 0)
            if status != 0:
                raise RuntimeError(f"{name} returned status {status}")

        return call

    def bind_batches(self, args: list[NDArray[np.float64]], results: list[NDArray[np.float64]],
                     *, shared: tuple[int, ...] = ()) -> tuple[Callable[[], None], ...]:
        """:meth:`bind` on arrays that hold the inputs and outputs of several calls one after
        the other: every result, and every input not listed in ``shared`` (indices of inputs
        passed whole to each call), holds ``n`` blocks of the function's size. Returns ``n``
        bound calls, the ``j``-th evaluating block ``j`` in place (from this thread only, as
        :meth:`bind`)."""
        n_args = len(args)
        arrays = [*args, *results]
        sizes = [*self.sizes_in, *self.sizes_out]
        batched = [i for i in range(len(arrays)) if i >= n_args or i not in shared]
        n_blocks = arrays[batched[0]].size // sizes[batched[0]] if batched else 1
        for i in batched:
            if (n_blocks < 1 or arrays[i].size != n_blocks * sizes[i]
                    or not arrays[i].flags.c_contiguous):
                raise ValueError(f"{self.name}: every batched array must hold {n_blocks} "
                                 f"contiguous blocks of its size ({sizes[i]})")
        calls = []
        for j in range(n_blocks):
            views = [a.reshape(-1)[j * sizes[i]:(j + 1) * sizes[i]] if i in batched else a
                     for i, a in enumerate(arrays)]
            calls.append(self.bind(views[:n_args], views[n_args:]))
        return tuple(calls)


@dataclass(frozen=True)
class Integrator:
    """Numeric functions for one whip structure.

    Attributes
    ----------
    chunk
        ``(x0, acc, h, k, b) -> (X, lam, res, aux)`` over :data:`CHUNK_STEPS` steps
        (see :func:`mocapwhip.whip.model.chunk_function`).
    short_chunk
        The same over :data:`SHORT_CHUNK_STEPS` steps (where the step is refined).
    accel
        ``(q, dq, acc, k, b) -> (ddq, lam)`` (see :func:`mocapwhip.whip.model.accel_function`).
    dense, dense_tip
        ``(ya, yb, sh, acc, k, b) -> (y, lam, aux)`` on :data:`DENSE_BATCH` output times, with
        the full geometry or the tip only (see
        :func:`mocapwhip.whip.model.dense_batch_function`).
    chunk_steps
        Steps per ``chunk`` call.
    driver
        The compiled ``driver.c`` (with the compiled functions; else ``None``): see
        :meth:`steps` and :meth:`sample`.
    compiled
        Whether the functions are compiled C code (``False``: CasADi virtual machine).
    library
        Path of the shared library, or ``None``.
    """

    chunk: ca.Function
    short_chunk: ca.Function
    accel: ca.Function
    dense: ca.Function
    dense_tip: ca.Function
    chunk_steps: int
    compiled: bool
    library: Path | None
    chunk_c: CFunction | None = None
    short_chunk_c: CFunction | None = None
    accel_c: CFunction | None = None
    dense_c: CFunction | None = None
    dense_tip_c: CFunction | None = None
    driver: ctypes.CDLL | None = None
    _threads: threading.local = field(default_factory=threading.local, init=False, repr=False,
                                      compare=False)

    def workspace(self) -> Workspace:
        """This thread's :class:`Workspace` (made on first use; a new one while it is in use).
        Hold it with ``with integ.workspace() as ws:``."""
        ws = getattr(self._threads, "workspace", None)
        if ws is not None and not ws.busy:
            return ws
        fresh = Workspace(self)
        if ws is None:
            self._threads.workspace = fresh
        return fresh

    def steps(self, x0: NDArray[np.float64], acc: NDArray[np.float64], h: float, tol: float,
              max_defect: float, max_rotation: float, k: NDArray[np.float64],
              b: NDArray[np.float64], out: tuple[NDArray[np.float64], ...], row: int,
              bad_res: NDArray[np.float64]) -> int:
        """Steps of ``h`` (s) in one compiled call, each the generated step, until the last or
        the first that fails a check (see ``driver.c``, ``whip_steps``; ``tol`` ``inf`` for no
        error check).

        ``x0`` (4N,) the state before the first step; ``acc`` (n_sub, 6) the handle
        accelerations at every step's stage times; ``out`` the arrays ``(states, lam, aux,
        defect, error)`` ((cap, 4N), (cap, 2), (cap, 2N + 3), (cap,), (cap,)) whose rows from
        ``row`` on receive the accepted steps (room for ``n_sub`` is needed); ``bad_res``
        (3,) the failing step's ``res``. Returns the number of steps accepted. Only with
        :attr:`driver`.
        """
        states, lam, aux, defect, error = out
        n_sub, nx = acc.shape[0], x0.size
        if states.shape[0] - row < n_sub:
            raise ValueError("steps: the output arrays have no room for the steps")
        for arr in (x0, acc, k, b, bad_res, *out):
            if arr.dtype != np.float64 or not arr.flags.c_contiguous:
                raise ValueError("steps: the arrays must be contiguous float64")
        f8 = 8
        done = self.driver.whip_steps(
            nx // model.STATE_BLOCKS, x0.ctypes.data, acc.ctypes.data, n_sub, h, tol,
            max_defect, max_rotation, k.ctypes.data, b.ctypes.data,
            states.ctypes.data + f8 * nx * row, lam.ctypes.data + f8 * 2 * row,
            aux.ctypes.data + f8 * aux.shape[1] * row, defect.ctypes.data + f8 * row,
            error.ctypes.data + f8 * row, bad_res.ctypes.data)
        if done < 0:
            raise RuntimeError(f"whip_steps {_DRIVER_ERRORS.get(done, f'failed ({done})')}")
        return int(done)

    def sample(self, t_grid: NDArray[np.float64], states: NDArray[np.float64],
               lams: NDArray[np.float64], step_aux: NDArray[np.float64],
               t_out: NDArray[np.float64], acc_out: NDArray[np.float64],
               k: NDArray[np.float64], b: NDArray[np.float64], on_grid: float,
               out: tuple[NDArray[np.float64], ...], *, geometry: bool) -> None:
        """The motion at the sorted output times ``t_out`` from the accepted steps, in one
        compiled call (``driver.c``, ``whip_sample``): step-end values where an output lies
        within ``on_grid`` of a step's length from a step end, else the dense output.

        ``t_grid`` (m + 1,), ``states`` (m + 1, 4N), ``lams`` (m + 1, 2), ``step_aux``
        (m + 1, 2N + 3) the steps; ``acc_out`` (n, 2) the handle acceleration at the outputs;
        ``out`` the arrays ``(q, dq, lam, aux)`` ((n, N), (n, N), (n, 2), (n, 2N + 3) with
        ``geometry``, else (n, 2): the tip relative to the handle) written in place. Only with
        :attr:`driver`.
        """
        q, dq, lam, aux = out
        n = q.shape[1]
        m = t_grid.size - 1
        naux = 2 * n + model.AUX_ENERGY if geometry else 2
        shapes = ((t_grid, (m + 1,)), (states, (m + 1, model.STATE_BLOCKS * n)),
                  (lams, (m + 1, 2)), (step_aux, (m + 1, 2 * n + model.AUX_ENERGY)),
                  (t_out, (t_out.size,)), (acc_out, (t_out.size, 2)), (k, (n,)), (b, (n,)),
                  (q, (t_out.size, n)), (dq, (t_out.size, n)), (lam, (t_out.size, 2)),
                  (aux, (t_out.size, naux)))
        for arr, shape in shapes:
            if arr.dtype != np.float64 or not arr.flags.c_contiguous or arr.shape != shape:
                raise ValueError(f"sample: need a contiguous float64 array of shape {shape}")
        if m < 1:
            raise ValueError("sample: need at least one step")
        status = self.driver.whip_sample(
            n, m, t_grid.ctypes.data, states.ctypes.data, lams.ctypes.data,
            step_aux.ctypes.data, t_out.size, t_out.ctypes.data, acc_out.ctypes.data,
            k.ctypes.data, b.ctypes.data, int(geometry), on_grid, q.ctypes.data,
            dq.ctypes.data, lam.ctypes.data, aux.ctypes.data)
        if status != 0:
            raise RuntimeError(f"whip_sample {_DRIVER_ERRORS.get(status, f'failed ({status})')}")

    def bind_chunk(self, x0: NDArray[np.float64], acc: NDArray[np.float64],
                   h: NDArray[np.float64], k: NDArray[np.float64], b: NDArray[np.float64],
                   states: NDArray[np.float64], lam: NDArray[np.float64],
                   res: NDArray[np.float64], aux: NDArray[np.float64], *,
                   short: bool = False) -> Callable[[], None]:
        """One chunk (:data:`CHUNK_STEPS`, or :data:`SHORT_CHUNK_STEPS` with ``short``) on
        fixed buffers shaped as in :meth:`run_chunk` (``h`` a (1,) array): a callable that runs
        it on their current contents."""
        fun_c = self.short_chunk_c if short else self.chunk_c
        if fun_c is not None:
            return fun_c.bind([x0, acc, h, k, b], [states, lam, res, aux])
        fun = self.short_chunk if short else self.chunk

        def call() -> None:
            xs, ls, rs, au = fun(x0, acc.T, float(h[0]), k, b)
            states[...] = np.asarray(xs).T
            lam[...] = np.asarray(ls).T
            res[...] = np.asarray(rs).T
            aux[...] = np.asarray(au).T

        return call

    def run_chunk(self, x0: NDArray[np.float64], acc: NDArray[np.float64], h: float,
                  k: NDArray[np.float64], b: NDArray[np.float64], states: NDArray[np.float64],
                  lam: NDArray[np.float64], res: NDArray[np.float64],
                  aux: NDArray[np.float64]) -> None:
        """One chunk in place: ``acc`` (chunk_steps, 6) -> ``states`` (chunk_steps, 4N),
        ``lam`` (chunk_steps, 2), ``res`` (chunk_steps, 3), ``aux`` (chunk_steps, 2N + 3)
        (C-ordered, time on axis 0)."""
        if self.chunk_c is not None:
            self.chunk_c([np.ascontiguousarray(x0, dtype=float),
                          np.ascontiguousarray(acc, dtype=float), np.array([float(h)]),
                          np.ascontiguousarray(k, dtype=float),
                          np.ascontiguousarray(b, dtype=float)], [states, lam, res, aux])
            return
        xs, ls, rs, au = self.chunk(x0, acc.T, h, k, b)
        states[...] = np.asarray(xs).T
        lam[...] = np.asarray(ls).T
        res[...] = np.asarray(rs).T
        aux[...] = np.asarray(au).T

    def bind_initial(self, q: NDArray[np.float64], dq: NDArray[np.float64],
                     acc: NDArray[np.float64], k: NDArray[np.float64], b: NDArray[np.float64],
                     ddq: NDArray[np.float64], lam: NDArray[np.float64]) -> Callable[[], None]:
        """:meth:`initial` on fixed buffers, in place: a callable that runs it on their current
        contents."""
        if self.accel_c is not None:
            return self.accel_c.bind([q, dq, acc, k, b], [ddq, lam])

        def call() -> None:
            ddq[...], lam[...] = (np.asarray(v, dtype=float).ravel()
                                  for v in self.accel(q, dq, acc, k, b))

        return call

    def initial(self, q: NDArray[np.float64], dq: NDArray[np.float64],
                acc: NDArray[np.float64], k: NDArray[np.float64], b: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The accelerations ``ddq`` (N,) and handle force ``lam`` (2,) of one state."""
        if self.accel_c is not None:
            ddq = np.empty(q.size)
            lam = np.empty(2)
            self.accel_c([np.ascontiguousarray(v, dtype=float) for v in (q, dq, acc, k, b)],
                         [ddq, lam])
            return ddq, lam
        ddq, lam = self.accel(q, dq, acc, k, b)
        return np.asarray(ddq, dtype=float).ravel(), np.asarray(lam, dtype=float).ravel()

    def bind_dense(self, coef: NDArray[np.float64], sh: NDArray[np.float64],
                   acc: NDArray[np.float64], k: NDArray[np.float64], b: NDArray[np.float64],
                   y: NDArray[np.float64], lam: NDArray[np.float64], aux: NDArray[np.float64],
                   *, geometry: bool) -> tuple[Callable[[], None], ...]:
        """Dense output on buffers of whole batches: the arrays of :meth:`run_dense` with
        ``m * DENSE_BATCH`` rows (``k``, ``b`` (N,) shared); the ``j``-th of the ``m`` calls
        returned evaluates rows ``j * DENSE_BATCH`` to ``(j + 1) * DENSE_BATCH`` in place."""
        k = np.ascontiguousarray(k, dtype=float)
        b = np.ascontiguousarray(b, dtype=float)
        fun_c = self.dense_c if geometry else self.dense_tip_c
        if fun_c is not None:
            return fun_c.bind_batches([coef, sh, acc, k, b], [y, lam, aux], shared=(3, 4))

        def batch(j: int) -> Callable[[], None]:
            part = slice(j * DENSE_BATCH, (j + 1) * DENSE_BATCH)
            return lambda: self.run_dense(coef[part], sh[part], acc[part], k, b, y[part],
                                          lam[part], aux[part], geometry=geometry)

        return tuple(batch(j) for j in range(coef.shape[0] // DENSE_BATCH))

    def run_dense(self, coef: NDArray[np.float64], sh: NDArray[np.float64],
                  acc: NDArray[np.float64], k: NDArray[np.float64], b: NDArray[np.float64],
                  y: NDArray[np.float64], lam: NDArray[np.float64], aux: NDArray[np.float64],
                  *, geometry: bool) -> None:
        """Dense output of :data:`DENSE_BATCH` times in place: ``coef`` (batch, 6N),
        ``sh`` (batch, 2), ``acc`` (batch, 2) -> ``y`` (batch, 2N), ``lam`` (batch, 2),
        ``aux`` (batch, 2N + 3) with ``geometry``, else (batch, 2) (C-ordered)."""
        fun_c = self.dense_c if geometry else self.dense_tip_c
        if fun_c is not None:
            fun_c([coef, sh, acc, np.ascontiguousarray(k, dtype=float),
                   np.ascontiguousarray(b, dtype=float)], [y, lam, aux])
            return
        fun = self.dense if geometry else self.dense_tip
        ys, ls, au = fun(coef.T, sh.T, acc.T, k, b)
        y[...] = np.asarray(ys).T
        lam[...] = np.asarray(ls).T
        aux[...] = np.asarray(au).T


class Workspace:
    """One thread's buffers for an :class:`Integrator`'s compiled functions, bound once.

    A simulation fills the inputs, runs the bound calls and copies the outputs out; use it as a
    context manager (``with integ.workspace() as ws:``), so that a nested simulation in the
    same thread takes another one.

    Attributes
    ----------
    x, acc, h, k, b, states, lam, res, aux
        The chunk's input and output buffers (:meth:`Integrator.run_chunk`'s shapes; ``h``
        (1,)); ``run_chunk()`` runs :data:`CHUNK_STEPS` steps on them, ``run_short()``
        :data:`SHORT_CHUNK_STEPS` steps on their first rows.
    q0, dq0, acc0, ddq0, lam0
        :meth:`Integrator.initial`'s inputs and outputs; ``run_initial()``.
    coef, sh, dacc, y, dlam, daux, daux_tip
        :meth:`Integrator.run_dense`'s arrays for :data:`DENSE_BATCHES` batches of
        :data:`DENSE_BATCH` rows (``daux`` with the geometry, ``daux_tip`` the tip only);
        ``run_dense[j]()`` and ``run_dense_tip[j]()`` evaluate batch ``j``.

    The chunks' and dense batches' buffers (about 3.5 MB for 20 links) are made only for an
    integrator without :attr:`Integrator.driver`, which steps and samples in its own calls.
    """

    def __init__(self, integ: Integrator) -> None:
        nx = int(integ.chunk.nnz_in(0))
        n = nx // model.STATE_BLOCKS
        cs, ss, rows = integ.chunk_steps, SHORT_CHUNK_STEPS, DENSE_BATCH * DENSE_BATCHES
        self.busy = False
        self.k, self.b = np.zeros(n), np.zeros(n)
        self.q0, self.dq0, self.acc0 = np.zeros(n), np.zeros(n), np.zeros(2)
        self.ddq0, self.lam0 = np.zeros(n), np.zeros(2)
        self.run_initial = integ.bind_initial(self.q0, self.dq0, self.acc0, self.k, self.b,
                                              self.ddq0, self.lam0)
        if integ.driver is not None:
            return
        self.x, self.acc, self.h = np.zeros(nx), np.zeros((cs, 6)), np.zeros(1)
        self.states, self.lam = np.zeros((cs, nx)), np.zeros((cs, 2))
        self.res, self.aux = np.zeros((cs, model.RES_SIZE)), np.zeros((cs, 2 * n + 3))
        self.run_chunk = integ.bind_chunk(self.x, self.acc, self.h, self.k, self.b, self.states,
                                          self.lam, self.res, self.aux)
        self.run_short = integ.bind_chunk(self.x, self.acc[:ss], self.h, self.k, self.b,
                                          self.states[:ss], self.lam[:ss], self.res[:ss],
                                          self.aux[:ss], short=True)
        self.coef, self.sh, self.dacc = np.zeros((rows, 6 * n)), np.zeros((rows, 2)), np.zeros(
            (rows, 2))
        self.y, self.dlam = np.zeros((rows, 2 * n)), np.zeros((rows, 2))
        self.daux, self.daux_tip = np.zeros((rows, 2 * n + 3)), np.zeros((rows, 2))
        self.run_dense = integ.bind_dense(self.coef, self.sh, self.dacc, self.k, self.b, self.y,
                                          self.dlam, self.daux, geometry=True)
        self.run_dense_tip = integ.bind_dense(self.coef, self.sh, self.dacc, self.k, self.b,
                                              self.y, self.dlam, self.daux_tip, geometry=False)

    def __enter__(self) -> Workspace:
        self.busy = True
        return self

    def __exit__(self, *exc: object) -> None:
        self.busy = False


@functools.cache
def _driver_text() -> str:
    return DRIVER_SOURCE.read_text() + DRIVER_HEADER.read_text()


@functools.cache
def _adjoint_hash() -> str:
    return hashlib.sha256(ADJOINT_SOURCE.read_bytes()
                          + DRIVER_HEADER.read_bytes()).hexdigest()[:8]


def _key(params: WhipParams, chunk_steps: int, *, driver: bool = False) -> str:
    """The cache key of a library for ``params``' structure (with ``driver``: one that
    contains ``driver.c``, whose text is then part of the key)."""
    return _hashed_key(params.structure_key(), chunk_steps, driver, os.environ.get("CC", "gcc"))


@functools.lru_cache(maxsize=256)
def _hashed_key(structure: str, chunk_steps: int, driver: bool, cc: str) -> str:
    parts = [structure, model.MODEL_VERSION, str(model.N_NEWTON), str(chunk_steps),
             str(SHORT_CHUNK_STEPS), str(DENSE_BATCH), cc, " ".join(_CFLAGS), ca.__version__]
    if driver:
        parts.append(_driver_text())
    return hashlib.sha256("|".join(parts).encode()).hexdigest()[:20]


def _build(functions: list[ca.Function], target: Path, name: str,
           extra_sources: tuple[Path, ...] = ()) -> None:
    """Generate C for ``functions`` and compile it, with ``extra_sources``, to ``target``
    (atomically)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=".build-", dir=target.parent))
    try:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for fun in functions:
            cg.add(fun)
        cg.generate(str(tmpdir) + os.sep)
        lib = tmpdir / f"{name}.so"
        cmd = [os.environ.get("CC", "gcc"), *_CFLAGS, str(tmpdir / f"{name}.c"),
               *(str(p) for p in extra_sources), "-o", str(lib), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            raise RuntimeError(f"C compiler failed: {proc.stderr.strip()[:500]}")
        os.replace(lib, target)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def _functions(params: WhipParams) -> list[ca.Function]:
    """The CasADi functions of one library: chunks, accel, dense (geometry), dense (tip),
    then what ``driver.c`` calls: the step and the single dense outputs."""
    step = model.step_function(params)
    dense = model.dense_function(params, geometry=True)
    dense_tip = model.dense_function(params, geometry=False)
    return [model.chunk_function(params, CHUNK_STEPS, step=step),
            model.chunk_function(params, SHORT_CHUNK_STEPS, step=step),
            model.accel_function(params),
            model.dense_batch_function(params, DENSE_BATCH, geometry=True, one=dense),
            model.dense_batch_function(params, DENSE_BATCH, geometry=False, one=dense_tip),
            step, dense, dense_tip]


def _load_driver(lib: Path) -> ctypes.CDLL:
    """The library's ``driver.c`` functions with their C signatures."""
    drv = ctypes.CDLL(str(lib))
    ptr, lng, dbl = ctypes.c_void_p, ctypes.c_long, ctypes.c_double
    drv.whip_steps.restype = lng
    drv.whip_steps.argtypes = [lng, ptr, ptr, lng, dbl, dbl, dbl, dbl, ptr, ptr, ptr, ptr,
                               ptr, ptr, ptr, ptr]
    drv.whip_sample.restype = ctypes.c_int
    drv.whip_sample.argtypes = [lng, lng, ptr, ptr, ptr, ptr, lng, ptr, ptr, ptr, ptr,
                                ctypes.c_int, dbl, ptr, ptr, ptr, ptr]
    return drv


def _c_function(lib: Path, fun: ca.Function) -> CFunction:
    return CFunction(lib, fun.name(), [fun.nnz_in(i) for i in range(fun.n_in())],
                     [fun.nnz_out(i) for i in range(fun.n_out())])


def _load(lib: Path) -> Integrator:
    chunk = ca.external(f"whip_chunk{CHUNK_STEPS}", str(lib))
    short = ca.external(f"whip_chunk{SHORT_CHUNK_STEPS}", str(lib))
    accel = ca.external("whip_accel", str(lib))
    dense = ca.external(f"whip_dense{DENSE_BATCH}", str(lib))
    dense_tip = ca.external(f"whip_dense_tip{DENSE_BATCH}", str(lib))
    return Integrator(chunk=chunk, short_chunk=short, accel=accel, dense=dense,
                      dense_tip=dense_tip, chunk_steps=CHUNK_STEPS, compiled=True, library=lib,
                      chunk_c=_c_function(lib, chunk), short_chunk_c=_c_function(lib, short),
                      accel_c=_c_function(lib, accel),
                      dense_c=_c_function(lib, dense),
                      dense_tip_c=_c_function(lib, dense_tip), driver=_load_driver(lib))


def _load_or_build(params: WhipParams, key: str) -> Integrator:
    """Load the cached library; build it if missing, and rebuild it once if it fails to load."""
    name = f"whip_{key}"
    lib = cache_dir() / f"{name}.so"
    if lib.exists():
        try:
            return _load(lib)
        except Exception:  # noqa: BLE001 - a damaged cache file: build it again
            lib.unlink(missing_ok=True)
    _build(_functions(params), lib, name, (DRIVER_SOURCE,))
    return _load(lib)


def get_integrator(params: WhipParams, *, compile: bool = True) -> Integrator:
    """The integrator functions for ``params``' structure (built and cached on first use).

    Parameters
    ----------
    params
        The whip; only its structure matters (stiffness and damping are inputs).
    compile
        ``False`` skips the C compiler and uses CasADi's virtual machine.
    """
    key = _key(params, CHUNK_STEPS, driver=compile) + ("" if compile else "-vm")
    with _lock:
        found = _memory.get(key)
        if found is not None:
            return found
        if compile:
            try:
                integ = _load_or_build(params, key)
                _memory[key] = integ
                return integ
            except Exception as exc:  # noqa: BLE001 - any build problem falls back to the VM
                warnings.warn(f"whip model compilation failed, using CasADi's virtual machine "
                              f"(slower): {exc}", RuntimeWarning, stacklevel=2)
        chunk, short, accel, dense, dense_tip = _functions(params)[:5]
        integ = Integrator(chunk=chunk, short_chunk=short, accel=accel, dense=dense,
                           dense_tip=dense_tip,
                           chunk_steps=CHUNK_STEPS, compiled=False, library=None)
        _memory[key] = integ
        return integ


@dataclass(frozen=True)
class Sensitivity:
    """Compiled functions with forward sensitivities in ``n_dir`` directions.

    ``chunk`` (:data:`SENS_CHUNK_STEPS` steps, :func:`mocapwhip.whip.model.
    sensitivity_chunk_function`), ``accel`` (:func:`~mocapwhip.whip.model.
    sensitivity_accel_function`) and ``dense`` (:data:`DENSE_BATCH` outputs,
    :func:`~mocapwhip.whip.model.dense_sensitivity_batch_function`): each a callable
    ``(args, results)`` on C-ordered float64 arrays, as :class:`CFunction`.
    """

    n_dir: int
    chunk: Callable[[list, list], None]
    accel: Callable[[list, list], None]
    dense: Callable[[list, list], None]
    compiled: bool


def _vm_call(fun: ca.Function) -> Callable[[list, list], None]:
    """A CasADi function called like a :class:`CFunction` (on flat C-ordered arrays)."""

    def call(args: list, results: list) -> None:
        ins = [np.asarray(a, dtype=float).reshape(fun.size2_in(i), fun.size1_in(i)).T
               for i, a in enumerate(args)]
        outs = fun(*ins)
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        for arr, val in zip(results, outs, strict=True):
            arr[...] = np.asarray(val, dtype=float).T.reshape(arr.shape)

    return call


def get_sensitivity(params: WhipParams, n_dir: int, *, compile: bool = True) -> Sensitivity:
    """The sensitivity functions for ``params``' structure and ``n_dir`` directions (built
    and cached on first use, like :func:`get_integrator`)."""
    key = f"{_key(params, CHUNK_STEPS)}-sens{n_dir}" + ("" if compile else "-vm")
    with _lock:
        found = _memory.get(key)
        if found is not None:
            return found
        funs = [model.sensitivity_chunk_function(params, SENS_CHUNK_STEPS, n_dir),
                model.sensitivity_accel_function(params, n_dir),
                model.dense_sensitivity_batch_function(params, DENSE_BATCH, n_dir)]
        calls = None
        if compile:
            try:
                lib = cache_dir() / f"whip_{key}.so"
                if not lib.exists():
                    _build(funs, lib, f"whip_{key}".replace("-", "_"))
                calls = [_c_function(lib, f) for f in funs]
            except Exception as exc:  # noqa: BLE001 - any build problem falls back to the VM
                warnings.warn(f"whip sensitivity compilation failed, using CasADi's virtual "
                              f"machine (slower): {exc}", RuntimeWarning, stacklevel=2)
        compiled = calls is not None
        if calls is None:
            calls = [_vm_call(f) for f in funs]
        sens = Sensitivity(n_dir, *calls, compiled=compiled)
        _memory[key] = sens
        return sens


#: Steps per call of the compiled backward (reverse-mode) roll-out.
ADJ_CHUNK_STEPS = 32
#: Steps per call of the backward roll-out for the last steps taken back (the first ones).
ADJ_SHORT_STEPS = 8
#: Seeds (weighted sums of outputs) the compiled backward roll-out carries at once.
ADJ_SEEDS = 2
#: Version of the generated reverse-mode functions (part of their cache key).
ADJ_VERSION = "adj-v5"


@dataclass(frozen=True)
class Adjoint:
    """Compiled reverse-mode functions (transposed derivatives) for one whip structure.

    ``chunks[K]`` and ``short_chunks[K]`` (:data:`ADJ_CHUNK_STEPS` and
    :data:`ADJ_SHORT_STEPS` steps on K = 1 or :data:`ADJ_SEEDS` seeds,
    :func:`mocapwhip.whip.model.adjoint_chunk_function`), ``dense`` (:data:`DENSE_BATCH`
    outputs, :func:`~mocapwhip.whip.model.dense_adjoint_batch_function`) and ``accel``
    (:data:`ADJ_SEEDS` seeds, :func:`~mocapwhip.whip.model.adjoint_accel_function`): each a
    callable ``(args, results)`` on C-ordered float64 arrays, as :class:`CFunction`.
    ``driver``: the compiled ``adjoint.c`` (``whip_dense_adjoints``, ``whip_backward``: the
    same passes in one call each, on the generated single output and step), or ``None`` in
    the virtual machine.
    """

    chunks: Mapping[int, Callable[[list, list], None]]
    short_chunks: Mapping[int, Callable[[list, list], None]]
    dense: Callable[[list, list], None]
    accel: Callable[[list, list], None]
    compiled: bool
    driver: ctypes.CDLL | None = None


def _adjoint_functions(params: WhipParams) -> list[ca.Function]:
    """The CasADi functions of the reverse-mode library: the backward chunks (1 and
    :data:`ADJ_SEEDS` seeds, long and short), the dense outputs' adjoints, the initial
    acceleration's."""
    funs, steps = [], []
    for n_seeds in (1, ADJ_SEEDS):
        step = model.adjoint_step_function(params, n_seeds)
        steps.append(step)
        funs += [model.adjoint_chunk_function(params, cs, n_seeds, step=step)
                 for cs in (ADJ_CHUNK_STEPS, ADJ_SHORT_STEPS)]
    dense = model.dense_adjoint_function(params)
    # then what ``adjoint.c`` calls: the single steps and the single dense output
    return funs + [model.dense_adjoint_batch_function(params, DENSE_BATCH, one=dense),
                   model.adjoint_accel_function(params, ADJ_SEEDS), *steps, dense]


def _load_adjoint_driver(lib: Path) -> ctypes.CDLL:
    """The library's ``adjoint.c`` functions with their C signatures."""
    drv = ctypes.CDLL(str(lib))
    ptr, lng = ctypes.c_void_p, ctypes.c_long
    drv.whip_dense_adjoints.restype = ctypes.c_int
    drv.whip_dense_adjoints.argtypes = [lng, lng, ptr, lng, ptr, ptr, ptr, ptr, ptr, ptr, ptr,
                                        ptr, ptr, ptr]
    drv.whip_backward.restype = ctypes.c_int
    drv.whip_backward.argtypes = [lng, lng, lng, lng, ptr, ptr, ptr, ptr, ptr, ptr, ptr, ptr,
                                  ptr]
    return drv


def get_adjoint(params: WhipParams, *, compile: bool = True) -> Adjoint:
    """The reverse-mode functions for ``params``' structure (built and cached on first use,
    like :func:`get_integrator`; the key adds the chunk lengths, the seeds and
    :data:`ADJ_VERSION` to the integrator's)."""
    key = (f"{_key(params, CHUNK_STEPS)}-{ADJ_VERSION}-{ADJ_CHUNK_STEPS}-{ADJ_SHORT_STEPS}"
           f"x{ADJ_SEEDS}")
    if compile:  # the library holds adjoint.c too
        key += "-" + _adjoint_hash()
    else:
        key += "-vm"
    names = [f"whip_adj{n_seeds}_chunk{cs}" for n_seeds in (1, ADJ_SEEDS)
             for cs in (ADJ_CHUNK_STEPS, ADJ_SHORT_STEPS)]
    names += [f"whip_adj_dense{DENSE_BATCH}", f"whip_adj{ADJ_SEEDS}_accel"]
    with _lock:
        found = _memory.get(key)
        if found is not None:
            return found
        calls = driver = None
        if compile:
            try:
                lib = cache_dir() / f"whip_{key}.so"
                if not lib.exists():
                    _build(_adjoint_functions(params), lib, f"whip_{key}".replace("-", "_"),
                           (ADJOINT_SOURCE,))
                calls = [_c_function(lib, ca.external(name, str(lib))) for name in names]
                driver = _load_adjoint_driver(lib)
            except Exception as exc:  # noqa: BLE001 - any build problem falls back to the VM
                calls = driver = None
                warnings.warn(f"whip adjoint compilation failed, using CasADi's virtual "
                              f"machine (slower): {exc}", RuntimeWarning, stacklevel=2)
        compiled = calls is not None
        if calls is None:
            calls = [_vm_call(f) for f in _adjoint_functions(params)[:6]]
        adj = Adjoint(chunks={1: calls[0], ADJ_SEEDS: calls[2]},
                      short_chunks={1: calls[1], ADJ_SEEDS: calls[3]}, dense=calls[4],
                      accel=calls[5], compiled=compiled, driver=driver)
        _memory[key] = adj
        return adj
