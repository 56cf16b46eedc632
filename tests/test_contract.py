"""The controller contract: what the base class declares, and a controller registered in one line.

A minimal PD + gravity law, registered with ``register``, is offered wherever absmc offers a
choice of controllers (make_controller, the track and Monte Carlo scenarios, the command
line) and labelled by its own ``label`` in the figures and the summaries.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import absmc
from absmc import figures
from absmc import paper as paper_module
from absmc.controllers import CONTROLLERS, controller_label, register
from absmc.metrics import compute_metrics
from absmc.track import TrackScenario

NAME = "test_pd_gravity"
LABEL = "PD + gravity compensation (test)"


class PDGravity(absmc.Controller):
    """τ = G(q) − K_p z1 − K_d ż1: a law without observer, adaptation or safety layer."""

    name = NAME
    label = LABEL

    def _reset_state(self) -> None:
        """No state of its own."""

    def law(self, z1, dz1, a_d, v, terms):
        """PD on the errors [N·m] plus the model's gravity."""
        return terms.G - 400.0 * z1 - 40.0 * dz1


@pytest.fixture
def registered():
    """PDGravity registered (one line), and the registry as it was afterwards."""
    before = dict(CONTROLLERS)
    register(PDGravity)
    yield PDGravity
    CONTROLLERS.clear()
    CONTROLLERS.update(before)


def test_the_base_class_declares_what_the_package_reads(paper):
    ctrl = PDGravity(paper)
    assert (ctrl.observer, ctrl.safety, ctrl.fault) == (None, None, None)
    assert ctrl.safety_report() is None and ctrl.diagnostics() == {}
    assert ctrl.label == LABEL and absmc.Controller.label == ""


def test_the_ndo_s_diagnostics_are_its_condition_and_sup_mdot(paper):
    ctrl = absmc.NDOABSMC(paper)
    res = absmc.simulate(ctrl, absmc.paper_reference(), duration=0.2)
    diagnostics = ctrl.diagnostics()
    assert diagnostics == ctrl.observer.diagnostics()
    assert diagnostics["mdot_norm_sup"] == ctrl.observer.mdot_norm_sup > 0.0
    held = ctrl.observer.eps > ctrl.observer.mdot_norm_sup
    assert diagnostics["observer_condition_held"] is held
    assert {k: res.info[k] for k in diagnostics} == diagnostics
    momentum = absmc.NDOABSMC(paper, observer=absmc.MomentumObserver(20.0, 1e-3))
    assert momentum.diagnostics() == {}  # no design condition of its own to report


def test_a_compiled_controller_reports_its_safety_layer_only_when_it_has_one(paper):
    assert absmc.SMC(paper).safety_report() is None
    guarded = absmc.SMC(paper, safety=absmc.Safety(torque_rate_limit=1e3))
    absmc.simulate(guarded, absmc.paper_reference(), duration=0.1)
    report = guarded.safety_report()
    assert set(report) == {"saturated", "rate_limited", "position_guard", "held", "fault"}


def test_a_controller_registered_in_one_line_is_made_by_name_and_runs(registered, paper):
    assert CONTROLLERS[NAME] is PDGravity and list(CONTROLLERS)[:3] == ["smc", "absmc",
                                                                          "ndo_absmc"]
    ctrl = absmc.make_controller(NAME, paper)
    res = absmc.simulate(ctrl, absmc.paper_reference(), duration=0.5)
    assert isinstance(ctrl, PDGravity) and (res.controller, res.label) == (NAME, LABEL)
    assert np.abs(res.z1[-1]).max() < 0.05  # it tracks
    assert res.info == {}  # no safety layer, no observer


def test_a_class_without_a_safety_layer_refuses_one_by_name(registered, paper):
    with pytest.raises(absmc.ConfigurationError, match="runs no safety layer"):
        absmc.make_controller(NAME, paper, safety=absmc.Safety(torque_rate_limit=1e3))


def test_the_scenarios_offer_a_registered_controller(registered):
    assert TrackScenario(controllers=(NAME, "smc")).controllers == (NAME, "smc")
    with pytest.raises(absmc.ConfigurationError, match=NAME):  # named among the choices
        TrackScenario(controllers=("no_such_controller",))


def test_absmc_info_lists_a_registered_controller_with_its_label(registered, paper):
    from absmc.info import robot_info

    assert f"{NAME} ({LABEL})" in robot_info(paper).splitlines()[-1]


def test_the_command_line_offers_a_registered_controller(registered):
    from absmc.cli.parser import build_parser

    track = build_parser().parse_args(["track", "ur5", "--controller", NAME])
    assert track.controller == NAME
    helps = [a.help for a in _subparser(build_parser(), "track")._actions
             if "--controller" in a.option_strings]
    assert NAME in helps[0] and "smc" in helps[0]


def _subparser(parser, name):
    """The sub-command parser ``name`` of ``parser``."""
    import argparse

    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices[name]


def test_figures_and_summaries_label_a_run_by_its_controller_s_label(registered, paper,
                                                                        tmp_path, monkeypatch):
    res = absmc.simulate(PDGravity(paper), absmc.paper_reference(), duration=0.3)
    drawn = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: drawn.append(fig) or path)
    figures.torque_figure({NAME: res}, tmp_path / "torques.png")
    assert drawn[0].axes[0].get_title() == f"{LABEL}, joint 1"
    figures.pyplot().close(drawn[0])
    assert controller_label(NAME) == LABEL
    assert controller_label("not_registered") == "not_registered"
    table = paper_module.comparison_table({NAME: compute_metrics(res)})
    assert LABEL in table


def test_register_refuses_what_is_not_a_named_controller_or_a_taken_name(registered):
    class Unnamed(PDGravity):
        name = ""

    class Taker(PDGravity):
        pass

    for bad in (Unnamed, object, absmc.Robot):
        with pytest.raises(absmc.ConfigurationError, match="Controller subclass"):
            register(bad)
    with pytest.raises(absmc.ConfigurationError, match="is taken by"):
        register(Taker)
    assert register(PDGravity) is PDGravity  # the same class again: no change


def test_the_old_label_tables_still_answer_with_a_deprecation_warning():
    old = {"smc": "conventional SMC", "absmc": "adaptive backstepping SMC",
           "ndo_absmc": "NDO + adaptive backstepping SMC",
           "ndo_absmc_gmo": "momentum observer + adaptive backstepping SMC"}
    with pytest.warns(DeprecationWarning, match="METHOD_NAMES"):  # every registered class's
        assert old.items() <= paper_module.METHOD_NAMES.items()
    with pytest.warns(DeprecationWarning, match="LABELS"):  # the classes' labels
        labels = figures.LABELS
    assert {k: old[k] for k in ("smc", "absmc", "ndo_absmc")}.items() <= labels.items()
    assert labels["pd_gravity"] == "PD + gravity"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert paper_module.method_label(paper_module.GMO_CONTROLLER) == old["ndo_absmc_gmo"]
        assert [controller_label(n) for n in ("smc", "absmc", "ndo_absmc")] == [
            old["smc"], old["absmc"], old["ndo_absmc"]]


def test_a_law_reads_the_torque_of_the_last_period_as_tau_prev(paper):
    seen = []

    class Recording(PDGravity):
        def law(self, z1, dz1, a_d, v, terms):
            seen.append(None if self.tau_prev is None else self.tau_prev.copy())
            return super().law(z1, dz1, a_d, v, terms)

    ctrl = Recording(paper)
    q, zero = np.array([0.1, -0.2]), np.zeros(2)
    ctrl.reset(q)
    ctrl(q, zero, zero, zero, zero)
    applied = np.array([1.0, -2.0])
    second = ctrl(q, zero, zero, zero, zero, tau_applied=applied)
    ctrl(q, zero, zero, zero, zero)
    assert seen[0] is None
    np.testing.assert_array_equal(seen[1], applied)  # what the caller says was applied
    np.testing.assert_array_equal(seen[2], second)  # else what it returned
