"""The pieces a compiled control period is composed of, and how each is compiled (§8.1).

A compiled period is a fixed sequence of stages (docs/design.md §8.1): the frame's
``start`` (input checks, z1, ż1, the symmetric M), the safety layer's ``guard``, a law's
``prepare`` (what it asks Pinocchio for: the regressor's velocities), the observer's
``estimate``, the law's ``law``, the commits (``law_commit``,
``observer_commit``, the frame's ``commit``), the safety layer's ``shape`` and the law's
``hedge``. Each stage is a :class:`Piece`: one numba kernel with the one array signature
:data:`ARRAY_SIG` that every piece has, and its raw-pointer twin with the one C signature
:data:`RAW_SIG`, compiled once per machine into numba's cache. absmc._native's Step calls
the twins by address in that order; without the extension the same kernels are called in
the same order from Python (:mod:`absmc.compiled.step`). A law, an observer and the safety
layer are written once each; any combination of them runs compiled with no code of its own.

Every piece takes the same arguments: the measured state and the reference sample, the
dynamics M (Pinocchio's upper triangle, read by ``start`` only), C and G, the frame's
buffers (:mod:`absmc.compiled.layout`) and its owner's own buffers: rows (R, nv),
matrices (K, nv, nv) and scalars (S,), laid out by the owner's file. It returns an int64:
a status for ``start``, whether the frame's fault torque replaced the law for ``guard``,
whether its result is finite for ``estimate`` and ``law`` (nothing is committed unless all
are), 0 otherwise.

A raw twin is two lines in its owner's file::

    def _law_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):
        return law(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS, SIZE))

(numba caches module-level functions, not closures made by a factory.)
"""

from __future__ import annotations

import atexit
import importlib
import subprocess
import sys
from typing import NamedTuple

import numba as nb

from absmc.compiled.layout import F_MATS, F_ROWS, FS_SIZE
from absmc.compiled.linalg import JIT

_vec = nb.float64[:]
_mat = nb.float64[:, :]
_mat3 = nb.float64[:, :, :]
_ptr = nb.types.CPointer(nb.float64)

#: The array signature of every piece: (q, q̇, q_d, q̇_d, q̈_d, M, C, G, frame rows, frame
#: matrices, frame scalars, own rows, own matrices, own scalars) -> int64.
ARRAY_SIG = nb.int64(_vec, _vec, _vec, _vec, _vec, _mat, _mat, _vec, _mat, _mat3, _vec, _mat,
                     _mat3, _vec)
#: The C signature of every raw twin: (frame buffers, own buffers, q, q̇, q_d, q̇_d, q̈_d, M,
#: C, G, nq, nv) -> int64; M and C column-major (Pinocchio's), the buffers as pointer arrays.
RAW_SIG = nb.int64(nb.types.CPointer(_ptr), nb.types.CPointer(_ptr), _ptr, _ptr, _ptr, _ptr,
                   _ptr, _ptr, _ptr, _ptr, nb.int64, nb.int64)

#: The stages of a period, in the order they run (docs/design.md §8.1).
STAGES = ("start", "guard", "prepare", "estimate", "law", "law_commit", "observer_commit",
          "commit", "shape", "hedge")


def piece(fn):
    """Njit ``fn`` as a piece of :data:`ARRAY_SIG`, compiled on first use (:func:`entry`)."""
    kernel = nb.njit(**JIT)(fn)
    kernel.fixed_signature = ARRAY_SIG
    return kernel


def fixed(signature):
    """Njit a kernel that has one signature, compiled on first use (:func:`entry_point`)."""
    def decorate(fn):
        kernel = nb.njit(**JIT)(fn)
        kernel.fixed_signature = signature
        return kernel
    return decorate


def entry_point(kernel):
    """The compiled function behind a kernel of one signature, compiled (or loaded) now.

    Calling it skips numba's per-call type dispatch (about 0.4 µs of a 14-argument
    call); an argument of the wrong type raises TypeError, as calling the kernel itself
    then does (no other signature is compiled). The kernel itself when numba does not
    expose the entry point.
    """
    signature = kernel.fixed_signature
    if signature.args not in kernel.overloads:
        kernel.compile(signature)
        kernel.disable_compile()
    try:
        return kernel.overloads[signature.args].entry_point
    except AttributeError:
        return kernel


@nb.njit(**JIT)
def views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, rows, mats, size):
    """A raw twin's arguments as the arrays of :data:`ARRAY_SIG` (own layout rows, mats, size)."""
    return (nb.carray(q, nq), nb.carray(v, nv), nb.carray(q_d, nq), nb.carray(v_d, nv),
            nb.carray(a_d, nv), nb.farray(M, (nv, nv)), nb.farray(C, (nv, nv)),
            nb.carray(G, nv), nb.carray(f[0], (F_ROWS, nv)), nb.carray(f[1], (F_MATS, nv, nv)),
            nb.carray(f[2], FS_SIZE), nb.carray(o[0], (rows, nv)),
            nb.carray(o[1], (mats, nv, nv)), nb.carray(o[2], size))


class Piece(NamedTuple):
    """One stage's code: its kernel (:func:`piece`) and its raw twin, named in its module."""

    kernel: object
    module: str
    raw: str

    @classmethod
    def of(cls, kernel, raw) -> Piece:
        """The piece of ``kernel`` whose raw twin is the module-level function ``raw``."""
        return cls(kernel, raw.__module__, raw.__name__)

    @property
    def entry(self):
        """The kernel's compiled entry point (:func:`entry_point`)."""
        return entry_point(self.kernel)

    @property
    def address(self) -> int:
        """The C address of the raw twin, compiled (or loaded from the cache) once."""
        return _compiled(self).address


_cfuncs: dict[tuple[str, str], object] = {}
#: Child processes compiling raw twins into numba's cache, by (module, name).
_compiling: dict[tuple[str, str], subprocess.Popen] = {}


def _compiled(p: Piece):
    key = (p.module, p.raw)
    if key not in _cfuncs:
        child = _compiling.pop(key, None)
        if child is not None:
            child.wait()
        raw = getattr(importlib.import_module(p.module), p.raw)
        _cfuncs[key] = nb.cfunc(RAW_SIG, cache=True)(raw)
    return _cfuncs[key]


def compile_in_background(pieces) -> None:
    """Start compiling these pieces' raw twins in a child process, into numba's cache.

    For a command that will need them later: on a cold cache (the first run after
    install) they are compiled on the other core while this process compiles what it
    needs first; on a warm cache the child only loads them. The child is killed if this
    process exits first; if it fails, :attr:`Piece.address` compiles here. Nothing is
    started for pieces this process has or a child compiles already.
    """
    todo = [p for p in pieces if (p.module, p.raw) not in _cfuncs
            and (p.module, p.raw) not in _compiling]
    if not todo:
        return
    names = ", ".join(f"({p.module!r}, {p.raw!r})" for p in todo)
    code = ("from absmc.compiled import pieces\n"
            f"for module, raw in [{names}]:\n"
            "    pieces._compiled(pieces.Piece(None, module, raw))\n")
    child = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    atexit.register(child.kill)  # no-op once it has exited
    for p in todo:
        _compiling[(p.module, p.raw)] = child
