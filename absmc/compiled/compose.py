"""A controller's compiled state and stages: a law, an optional observer, the safety layer.

:class:`CompiledLaw` is what a law's file declares (its stages and its layout);
:class:`ComposedState` holds the frame and each part's buffers and lists the stages of a
period in the order they run (docs/design.md §8.1). :func:`run_stages` runs them from
Python (the bindings path); absmc._native's Step runs the same stages, by address, in the
same order (``step_compute`` in ``_native.cpp``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from absmc.compiled.layout import Buffers, FrameState

#: Status codes of a period (also :mod:`absmc.compiled.frame`'s).
OK, BAD_INPUT, NONFINITE, BAD_APPLIED = 0, 1, 2, 3


class CompiledLaw(NamedTuple):
    """A law's compiled form, declared in its file (docs/design.md §10.1).

    Attributes:
        stages: ``"law"`` (τ into the frame's τ_new, 1 when finite), ``"law_commit"``
            and, for a law that adapts from s, ``"hedge"`` (docs/design.md §8.5): pieces of
            :mod:`absmc.compiled.pieces`.
        rows: R of its rows (R, nv).
        mats: K of its matrices (K, nv, nv).
        size: Its scalars.
        gain_rows: The row of each per-joint gain, by the name of :class:`absmc.Gains`'
            field.
        named: Rows the controller shows by name (``"s"``, ``"D_hat"``, ``"xi"``).
        regressor: For a law that needs the Slotine–Li regressor Y(q, q̇, q̇_r, q̈_r)
            (docs/design.md §12.9): ``regressor(state) -> (v_r, a_r, Y)``, the views of its
            buffers its ``prepare`` stage writes q̇_r, q̈_r into and Y is written to (nv,
            nv, nv × 10 bodies, column-major); ``None`` otherwise.
    """

    stages: Mapping
    rows: int
    mats: int
    size: int
    gain_rows: Mapping[str, int]
    named: Mapping[str, int]
    regressor: Callable | None = None

    def state(self, gains: Mapping[str, np.ndarray], nv: int, mats: int | None = None
              ) -> Buffers:
        """Its buffers for nv joints (``mats`` matrices when it depends on the robot)."""
        state = Buffers(nv, self.rows, self.mats if mats is None else mats, self.size, "law")
        for name, row in self.gain_rows.items():
            state.w[row] = gains[name]
        return state

    def reset(self, state: Buffers) -> None:
        """Zero every row but the gains', the matrices and the scalars.

        The controller sets its configuration scalars again after (``_configure``).
        """
        keep = set(self.gain_rows.values())
        for row in range(self.rows):
            if row not in keep:
                state.w[row] = 0.0
        state.m[...] = 0.0
        state.s[...] = 0.0


class ComposedState:
    """The buffers of one controller's step: the frame, the law's, the observer's, safety's.

    Args:
        frame: The frame (:class:`~absmc.compiled.layout.FrameState`).
        law: The law's declaration.
        law_state: Its buffers (:meth:`CompiledLaw.state`).
        safety: The safety layer's state (:class:`absmc.safety.state.SafetyState`).
        safety_stages: Its stages (:data:`absmc.safety.kernels.STAGES`), run when it is on.
        hedge: Whether the law's hedge runs after the safety layer's shaping.
    """

    def __init__(self, frame: FrameState, law: CompiledLaw, law_state: Buffers, safety,
                 safety_stages: Mapping, *, hedge: bool):
        self.frame, self.law, self.law_state, self.safety = frame, law, law_state, safety
        self._safety_stages = safety_stages
        self.observer: Buffers | None = None
        self._observer_stages: Mapping = {}
        self._hedge = hedge and "hedge" in law.stages

    def attach(self, observer_state: Buffers | None, stages: Mapping | None) -> None:
        """Run the step with this observer's stages inside it, or (``None``) without one."""
        self.observer = observer_state
        self._observer_stages = {} if observer_state is None else stages
        self.frame.observe(observer_state is not None)

    def stages(self) -> dict[str, tuple]:
        """{stage: (piece, own buffers)} of one period, in the order they run."""
        from absmc.compiled import frame
        from absmc.compiled.pieces import STAGES

        parts = [(frame.STAGES, self.frame), (self.law.stages, self.law_state),
                 (self._observer_stages, self.observer)]
        if self.safety.on:
            parts.append((self._safety_stages, self.safety))
        found = {}
        for stages, own in parts:
            for name, piece in stages.items():
                if name != "hedge" or (self._hedge and self.safety.on):
                    found[name] = (piece, own)
        return {name: found[name] for name in STAGES if name in found}

    def check_sizes(self) -> None:
        """Raise ValueError unless every buffer has its layout's size (C++ writes in them)."""
        for part in (self.frame, self.law_state, self.safety, self.observer):
            if part is not None:
                part.check_sizes()

    def regressor_buffers(self) -> tuple | None:
        """(q̇_r, q̈_r, Y) views when the law needs the regressor (:class:`CompiledLaw`)."""
        law = self.law
        return None if law.regressor is None else law.regressor(self.law_state)

    def row(self, name: str) -> np.ndarray | None:
        """The law's row of this name (a view), or ``None`` when the law has none."""
        row = self.law.named.get(name)
        return None if row is None else self.law_state.w[row]

    tau = property(lambda self: self.frame.tau, doc="τ sent at the last step (a view).")
    z1 = property(lambda self: self.frame.z1, doc="z1 = q ⊖ q_d of the last step (a view).")
    M = property(lambda self: self.frame.M, doc="The symmetrised M of the last step (a view).")
    parents = property(lambda self: self.frame.parents, doc="The kinematic tree (int64 view).")
    s = property(lambda self: self.row("s"), doc="The sliding variable s (a view), or None.")
    D_hat = property(lambda self: self.row("D_hat"), doc="The adaptive D̂ (a view), or None.")
    xi = property(lambda self: self.row("xi"), doc="The hedge ξ (a view), or None.")


def run_stages(stages: Mapping[str, tuple[Callable, tuple]], frame_args: tuple,
               undo: Callable | None = None, regressor: Callable | None = None) -> Callable:
    """``run(q, v, q_d, v_d, a_d, M, C, G) -> status``: the stages of one period, in Python.

    The sequence of absmc._native's ``step_compute``: ``start``; ``guard`` (its fault
    torque ends the period); ``prepare`` and the regressor; ``estimate`` and ``law``;
    nothing committed unless both are finite; the commits; ``shape``, ``hedge``.

    Args:
        stages: {stage: (entry point, own buffers)} (:meth:`ComposedState.stages`).
        frame_args: The frame's (w, m, s).
        undo: Called when the estimate or the law is not finite (an observer that runs in
            Python restores its state), or ``None``.
        regressor: ``regressor(q, v)`` writes the law's regressor after ``prepare``, or
            ``None``.
    """
    def call(name, q, v, q_d, v_d, a_d, M, C, G):
        entry, own = stages[name]
        return entry(q, v, q_d, v_d, a_d, M, C, G, *frame_args, *own)

    has = set(stages)

    def run(q, v, q_d, v_d, a_d, M, C, G):
        status = call("start", q, v, q_d, v_d, a_d, M, C, G)
        if status != OK:
            return status
        if "guard" in has and call("guard", q, v, q_d, v_d, a_d, M, C, G):
            return OK
        if "prepare" in has:
            call("prepare", q, v, q_d, v_d, a_d, M, C, G)
        if regressor is not None:
            regressor(q, v)
        ok = "estimate" not in has or call("estimate", q, v, q_d, v_d, a_d, M, C, G) != 0
        ok = call("law", q, v, q_d, v_d, a_d, M, C, G) != 0 and ok
        if not ok:
            if undo is not None:
                undo()
            return NONFINITE
        for name in ("law_commit", "observer_commit", "commit", "shape", "hedge"):
            if name in has:
                call(name, q, v, q_d, v_d, a_d, M, C, G)
        return OK
    return run
