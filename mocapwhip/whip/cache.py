"""Compiled whip integrators, cached on disk and in memory.

The integrator functions of :mod:`mocapwhip.whip.model` are generated to C by CasADi's
``CodeGenerator``, compiled with the system C compiler (``$CC``, default ``gcc``) into a shared
library and loaded with ``casadi.external``. Libraries live in
``platformdirs.user_cache_dir("mocapwhip")/whip`` (override the folder with the environment
variable ``MOCAPWHIP_CACHE_DIR``), named by a hash of the model structure (N, lengths, masses,
inertias, gravity), the scheme, the chunk length, the compiler flags and the CasADi version.
Only the first call with a new structure pays for the build; concurrent builders are safe
(build in a temporary folder, then an atomic rename).

If compilation fails (no compiler, ...), the same functions run in CasADi's virtual machine
(slower, same results) and :attr:`Integrator.compiled` is ``False``. Nothing is built at import.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from . import model
from .params import WhipParams

__all__ = ["Integrator", "get_integrator", "cache_dir", "CHUNK_STEPS"]

#: Steps per call of the compiled roll-out (longer runs call it repeatedly).
CHUNK_STEPS = 500
_CFLAGS = ("-O2", "-fPIC", "-shared")
_lock = threading.Lock()
_memory: dict[str, Integrator] = {}


@dataclass(frozen=True)
class Integrator:
    """Numeric functions for one whip structure.

    Attributes
    ----------
    chunk
        ``(x0, acc, h, k, b) -> (X, lam, res)`` over :data:`CHUNK_STEPS` steps
        (see :func:`mocapwhip.whip.model.chunk_function`).
    accel
        ``(q, dq, acc, k, b) -> (ddq, lam)`` (see :func:`mocapwhip.whip.model.accel_function`).
    chunk_steps
        Steps per ``chunk`` call.
    compiled
        Whether the functions are compiled C code (``False``: CasADi virtual machine).
    library
        Path of the shared library, or ``None``.
    """

    chunk: ca.Function
    accel: ca.Function
    chunk_steps: int
    compiled: bool
    library: Path | None


def cache_dir() -> Path:
    """The folder holding compiled whip libraries (created on demand)."""
    env = os.environ.get("MOCAPWHIP_CACHE_DIR")
    if env:
        base = Path(env)
    else:
        import platformdirs

        base = Path(platformdirs.user_cache_dir("mocapwhip"))
    return base / "whip"


def _key(params: WhipParams, chunk_steps: int) -> str:
    cc = os.environ.get("CC", "gcc")
    payload = "|".join([params.structure_key(), model.MODEL_VERSION, str(model.N_NEWTON),
                        str(chunk_steps), cc, " ".join(_CFLAGS), ca.__version__])
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


def _build(functions: list[ca.Function], target: Path, name: str) -> None:
    """Generate C for ``functions`` and compile it to ``target`` (atomically)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=target.parent))
    try:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for fun in functions:
            cg.add(fun)
        cg.generate(str(tmpdir) + os.sep)
        lib = tmpdir / f"{name}.so"
        cmd = [os.environ.get("CC", "gcc"), *_CFLAGS, str(tmpdir / f"{name}.c"), "-o", str(lib),
               "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            raise RuntimeError(f"C compiler failed: {proc.stderr.strip()[:500]}")
        os.replace(lib, target)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def get_integrator(params: WhipParams, *, compile: bool = True) -> Integrator:
    """The integrator functions for ``params``' structure (built and cached on first use).

    Parameters
    ----------
    params
        The whip; only its structure matters (stiffness and damping are inputs).
    compile
        ``False`` skips the C compiler and uses CasADi's virtual machine.
    """
    key = _key(params, CHUNK_STEPS) + ("" if compile else "-vm")
    with _lock:
        found = _memory.get(key)
        if found is not None:
            return found
        chunk = model.chunk_function(params, CHUNK_STEPS)
        accel = model.accel_function(params)
        integ = Integrator(chunk=chunk, accel=accel, chunk_steps=CHUNK_STEPS, compiled=False,
                           library=None)
        if compile:
            name = f"whip_{key}"
            lib = cache_dir() / f"{name}.so"
            try:
                if not lib.exists():
                    _build([chunk, accel], lib, name)
                integ = Integrator(chunk=ca.external(chunk.name(), str(lib)),
                                   accel=ca.external(accel.name(), str(lib)),
                                   chunk_steps=CHUNK_STEPS, compiled=True, library=lib)
            except Exception as exc:  # noqa: BLE001 - any build problem falls back to the VM
                warnings.warn(f"whip model compilation failed, using CasADi's virtual machine "
                              f"(slower): {exc}", RuntimeWarning, stacklevel=2)
        _memory[key] = integ
        return integ
