"""The interface every disturbance observer implements."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from absmc.robot import DynamicsTerms


class DisturbanceObserver(ABC):
    """Estimates the lumped disturbance d of docs/design.md §1 once per control period.

    The controller calls :meth:`reset` with the initial state, then :meth:`update` once
    per period with the measured state, the dynamics terms at it and the torque it
    applied over the period that just ended.

    An observer whose update also exists compiled declares it with ``runs_compiled =
    True`` and its two stages in :attr:`stages` (``"estimate"`` and ``"observer_commit"``,
    :mod:`absmc.compiled.pieces`), and keeps its state in ``self.state`` (an
    :class:`absmc.compiled.layout.Buffers` laid out in its own file); a controller's
    compiled step then runs those stages instead of calling :meth:`update`, whatever its
    law (docs/design.md §8.1). A subclass that overrides :meth:`update` runs its own update
    (``runs_compiled`` is then ``False`` unless it says otherwise).
    """

    #: Current estimate d̂ (nv,) in [N·m].
    d_hat: np.ndarray

    #: Whether a compiled kernel computes exactly :meth:`update` (docs/design.md §8.1).
    runs_compiled: bool = False
    #: The compiled stages by name (:mod:`absmc.compiled.pieces`), or ``None``.
    stages: dict | None = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "update" in cls.__dict__ and "runs_compiled" not in cls.__dict__:
            cls.runs_compiled = False  # its own update: no kernel computes it

    @abstractmethod
    def reset(self, nv: int) -> None:
        """Forget the past; d̂ = 0."""

    def use_tree(self, parents: np.ndarray) -> None:  # noqa: B027 -- a hook: most observers need no tree
        """Take M and C with the sparsity of this kinematic tree inside a compiled step.

        Args:
            parents: Each velocity coordinate's parent, −1 for a root
                (:func:`absmc.compiled.layout.tree_parents`).
        """

    def skip_sample(self) -> None:  # noqa: B027 -- a hook: nothing to do for most observers
        """The controller took no sample this period (its safety layer held the torque).

        The next :meth:`update` must not form its one-step estimate across the gap: it
        keeps d̂ and starts afresh from its own sample (docs/design.md §8.5). An observer
        that keeps a previous sample overrides this.
        """

    def diagnostics(self) -> dict:
        """Facts about the estimate since reset, for a run's ``info``; none by default.

        Returns:
            Names to JSON-ready values (numbers, booleans); the NDO gives its design
            condition and sup ‖Ṁ‖ (:meth:`NonlinearDisturbanceObserver.diagnostics`).
        """
        return {}

    @abstractmethod
    def update(self, v: np.ndarray, terms: DynamicsTerms, tau_prev: np.ndarray | None
               ) -> np.ndarray:
        """Take the sample at step k and return d̂_k (nv,) in [N·m].

        Args:
            v: Measured velocity q̇_k (nv,).
            terms: Dynamics at (q_k, q̇_k).
            tau_prev: Torque τ_{k−1} applied over the last period, ``None`` at k = 0.
        """
