"""The paper's scenario: the targets of the core issue, measured, not assumed."""

import numpy as np
import pytest

from absmc.metrics import compute_metrics
from absmc.paper import PaperScenario, run_paper


@pytest.fixture(scope="module")
def paper_metrics():
    results = run_paper(PaperScenario())
    return {name: compute_metrics(r) for name, r in results.items()}


@pytest.mark.slow
def test_ndo_absmc_settles_faster_than_the_papers_figures(paper_metrics):
    m = paper_metrics["ndo_absmc"]
    assert all(m.settled) and all(m.velocity_settled)
    assert m.settling_time_s[0] <= 0.8 and m.settling_time_s[1] <= 0.9
    assert max(m.velocity_settling_time_s) <= 0.8


@pytest.mark.slow
def test_ndo_absmc_chatters_less_than_the_paper_and_both_baselines(paper_metrics):
    ours = np.array(paper_metrics["ndo_absmc"].chatter_amplitude_Nm)
    assert ours[0] <= 0.02 and ours[1] <= 0.01
    for base in ("smc", "absmc"):
        assert np.all(ours < np.array(paper_metrics[base].chatter_amplitude_Nm))


@pytest.mark.slow
def test_observer_steady_error_below_ten_percent(paper_metrics):
    rel = paper_metrics["ndo_absmc"].observer_relative_rms_error
    assert max(rel) < 0.10


@pytest.mark.slow
def test_two_substeps_integrate_the_paper_arm_as_well_as_four():
    short = dict(duration=3.0)
    two = run_paper(PaperScenario(substeps=2, **short), controllers=("ndo_absmc", "smc"))
    four = run_paper(PaperScenario(substeps=4, **short), controllers=("ndo_absmc", "smc"))
    for name in two:
        assert np.abs(two[name].q - four[name].q).max() < 1e-10
        assert np.abs(two[name].tau - four[name].tau).max() < 1e-8
