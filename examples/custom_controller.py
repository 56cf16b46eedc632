"""A controller of one's own, in one file: gains, layout, compiled stage, class, ``@register``.

The recipe of docs/design.md §10.1 (``absmc/controllers/pd_gravity.py`` is the built-in
example). The law here is PD + gravity with an inertia feedforward,

    τ = G(q) + diag(M(q)) q̈_d − K_p z1 − K_d ż1   (− d̂ with an observer),

written once as a numba stage. absmc composes it with the frame's checks, any compiled
observer and the safety layer, and runs it on the native path (one C++ call per period):
no code per combination. Once registered it is made by name (``make_controller``), labelled
in figures and offered by ``--controller`` in a process that imported this file.

Run: ``python examples/custom_controller.py [--duration 10]``
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

import absmc
from absmc.compiled import pieces
from absmc.compiled.compose import CompiledLaw
from absmc.compiled.layout import D_OBS, DZ1, FS_OBSERVED, M_SYM, TAU_NEW, Z1
from absmc.controllers import CompiledController
from absmc.gains import LawGains
from absmc.track import track_setup


# 1. Its gains: a frozen LawGains subclass, each field one number or one per joint.
@dataclass(frozen=True)
class PDFeedforwardGains(LawGains):
    """K_p [N·m/rad] and K_d [N·m·s/rad], one number or one per joint, each > 0."""

    DOCS: ClassVar[dict[str, str]] = {"kp": "proportional gain K_p [N·m/rad]",
                                      "kd": "derivative gain K_d [N·m·s/rad]"}

    kp: float | tuple[float, ...] = 80.0
    kd: float | tuple[float, ...] = 18.0

    @classmethod
    def for_robot(cls, robot, q=None, **overrides) -> PDFeedforwardGains:
        """K_p = λγ M_ii, K_d = (λ + γ) M_ii at home: the ABSMC rule's error dynamics."""
        m = np.diag(robot.mass_matrix(robot.q_home if q is None else q))
        lam, gamma = absmc.Gains.paper().lam, absmc.Gains.paper().gamma
        values = {"kp": tuple(float(x) for x in lam * gamma * m),
                  "kd": tuple(float(x) for x in (lam + gamma) * m)}
        values.update(overrides)
        return cls(**values)


# 2. Its layout: the rows of its own buffer (ROWS, nv) hold the gains; no matrices, scalars.
KP, KD = range(2)
ROWS, MATS, SIZE = KD + 1, 0, 0


# 3. Its compiled stage: τ into the frame's τ_new, 1 when finite (nothing committed if not).
@pieces.piece
def law(q, v, q_d, v_d, a_d, M_pin, C, G, fw, fm, fs, w, m, s):
    """τ = G + M_ii q̈_d − K_p z1 − K_d ż1 (− d̂ with an observer); 1 when finite."""
    observed = fs[FS_OBSERVED] != 0.0
    ok = True
    for i in range(w.shape[1]):
        t = G[i] + fm[M_SYM, i, i] * a_d[i] - w[KP, i] * fw[Z1, i] - w[KD, i] * fw[DZ1, i]
        if observed:
            t = t - fw[D_OBS, i]
        fw[TAU_NEW, i] = t
        ok = ok and math.isfinite(t)
    return 1 if ok else 0


def _law_raw(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv):  # its C twin, two lines
    return law(*pieces.views(f, o, q, v, q_d, v_d, a_d, M, C, G, nq, nv, ROWS, MATS, SIZE))


COMPILED = CompiledLaw(stages={"law": pieces.Piece.of(law, _law_raw)}, rows=ROWS, mats=MATS,
                       size=SIZE, gain_rows={"kp": KP, "kd": KD}, named={})


# 4. The class, registered by its short name.
@absmc.register
class PDFeedforward(CompiledController):
    """PD + gravity + inertia feedforward (module docstring)."""

    name = "pd_feedforward"
    label = "PD + gravity + feedforward"
    gains_class = PDFeedforwardGains
    compiled_law = COMPILED


def main(duration: float) -> None:
    """Run the example (the module docstring says what it shows)."""
    ur5 = absmc.load_robot("ur5")
    setup = track_setup(ur5, duration=duration)             # absmc track's scenario
    for name in ("pd_gravity", "pd_feedforward"):
        ctrl = absmc.make_controller(name, ur5)              # its own gain rule
        result = absmc.simulate(ctrl, setup.reference, duration=duration, q0=setup.q0,
                                disturbance=setup.disturbance)
        z1 = result.q - result.q_ref
        rms = np.sqrt(np.mean(z1[len(z1) // 2:] ** 2))
        print(f"{ctrl.label:28s} RMS z1 over the 2nd half {rms:.2e} rad ({ctrl.path.name} path)")

    # The same law with the paper's observer and behind the safety layer: no new code.
    ndo = absmc.NonlinearDisturbanceObserver(eps=80.0, dt=1e-3)
    ctrl = PDFeedforward(ur5, observer=ndo, safety=absmc.Safety(torque_rate_limit=1000.0))
    result = absmc.simulate(ctrl, setup.reference, duration=duration, q0=setup.q0,
                            disturbance=setup.disturbance)
    z1 = result.q - result.q_ref
    print(f"{'… + NDO, behind the layer':28s} RMS z1 over the 2nd half "
          f"{np.sqrt(np.mean(z1[len(z1) // 2:] ** 2)):.2e} rad ({ctrl.path.name} path)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="run length [s]")
    main(parser.parse_args().duration)
