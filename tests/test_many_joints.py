"""Arms with many joints and branching trees: the sparse kernels compute the dense results.

The compiled step factors M and M + hεX along the kinematic tree (docs/design.md §8.6) and
decides the NDO's eigenvalue checks with LᵀDL inertia tests (§3.4). Here both are compared
with NumPy's dense solves and eigenvalues: on random symmetric positive definite matrices
with a tree's sparsity, on the real M of Talos (base fixed, all 32 joints) and Baxter's two
arms, and over runs on those robots.
"""

import warnings

import numpy as np
import pinocchio as pin
import pytest
import reference_impl as ref

import absmc
from absmc.compiled import bridge, linalg
from absmc.compiled.layout import chain_parents, lower_triangular_ones, tree_parents

BAXTER_ARMS = [f"{side}_{joint}" for side in ("left", "right")
               for joint in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")]
HEPS = (0.0, 1e-4, 0.1, 10.0)  # hε [kg·m²]: M's own factors, and the NDO's at small to large ε


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # example-robot-data's URDF inertia warnings
        if name == "talos":
            return absmc.load_robot("talos", mount_fixed=True, joints="all")
        return absmc.load_robot("baxter", joints=BAXTER_ARMS)


@pytest.fixture(scope="module", params=["talos", "baxter"])
def robot(request):
    return _load(request.param)


def related(parents):
    """(n, n) bool: whether one of i, j is an ancestor of the other (or i = j)."""
    n = len(parents)
    out = np.eye(n, dtype=bool)
    for i in range(n):
        j = parents[i]
        while j >= 0:
            out[i, j] = out[j, i] = True
            j = parents[j]
    return out


def random_tree(rng, n):
    """Parents of a random tree of n coordinates numbered depth first.

    Each is a root, or the child of the coordinate before it or of one of that one's
    ancestors.
    """
    parents = [-1]
    for k in range(1, n):
        path = [k - 1]
        while path[-1] >= 0:
            path.append(parents[path[-1]])
        parents.append(int(rng.choice(path)))  # −1 (a new root) ends every path
    return np.array(parents, dtype=np.int64)


def random_spd(rng, parents):
    """A random SPD matrix with the tree's sparsity: Lᵀ D L with L of the tree's pattern."""
    n = len(parents)
    L = np.eye(n)
    for i in range(n):
        j = parents[i]
        while j >= 0:
            L[i, j] = rng.normal()
            j = parents[j]
    return L.T @ np.diag(rng.uniform(0.01, 10.0, n)) @ L


def tree_solve(A, parents, heps, b):
    """(A + hεX)⁻¹ b by the kernels' factors, and whether every pivot was positive."""
    n = len(b)
    F, g, x = np.zeros((n, n)), np.zeros(n), np.zeros(n)
    ok = linalg._tree_factor(A, parents, heps, F, g)
    linalg._tree_solve(F, parents, g, b, x)
    return x, ok


def assert_solves(A, parents, rng):
    n = A.shape[0]
    for heps in HEPS:
        b = rng.normal(size=n)
        x, ok = tree_solve(A, parents, heps, b)
        dense = np.linalg.solve(A + heps * lower_triangular_ones(n), b)
        assert ok
        np.testing.assert_allclose(x, dense, rtol=0, atol=1e-12 * np.abs(dense).max())


def test_the_tree_of_a_model_is_pinocchios():
    talos = _load("talos")
    parents = tree_parents(talos.model)
    assert talos.nv == 32
    assert np.all(parents < np.arange(32))
    assert np.sum(parents == -1) == 3  # both legs and the torso hang from the fixed base
    np.testing.assert_array_equal(tree_parents(absmc.load_robot("ur5").model),
                                  chain_parents(6))
    parents = tree_parents(pin.buildSampleModelHumanoidRandom())  # a free flyer first
    np.testing.assert_array_equal(parents[:7], chain_parents(7))  # its 6 dofs, then a leg


def test_a_model_not_numbered_depth_first_gets_a_chain():
    model = pin.Model()
    inertia = pin.Inertia.Random()
    a = model.addJoint(0, pin.JointModelRX(), pin.SE3.Random(), "a")
    model.addJoint(0, pin.JointModelRY(), pin.SE3.Random(), "b")  # between a and a's child
    c = model.addJoint(a, pin.JointModelRZ(), pin.SE3.Random(), "c")
    for joint in (1, 2, c):
        model.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
    np.testing.assert_array_equal(tree_parents(model), chain_parents(3))
    with pytest.raises(ValueError, match="depth-first"):
        absmc.observers.ndo.NDOState(3, 1e-3, 1.0, 10).use_tree([-1, -1, 0])


def test_m_and_c_vanish_off_the_tree_on_both_paths(robot):
    """The kernels read M and C on the tree's pattern only (docs/design.md §8.6)."""
    off = ~related(tree_parents(robot.model))
    assert off.any()
    native = robot.native_model()
    assert native is not None
    rng = np.random.default_rng(0)
    data = robot.model.createData()
    for _ in range(5):
        q = pin.randomConfiguration(robot.model)
        v = rng.uniform(-2.0, 2.0, robot.nv)
        for M, C, _ in (bridge.bindings_dynamics(robot.model, data, q, v),
                        bridge.compiled_dynamics(native, q, v)):
            assert not np.any(M[off]) and not np.any(C[off])


@pytest.mark.parametrize("seed", range(20))
def test_the_tree_factors_solve_random_tree_sparse_systems(seed):
    rng = np.random.default_rng(seed)
    parents = random_tree(rng, int(rng.integers(1, 40)))
    assert_solves(random_spd(rng, parents), parents, rng)


def test_the_tree_factors_solve_with_a_real_inertia(robot):
    rng = np.random.default_rng(1)
    parents = tree_parents(robot.model)
    for _ in range(5):
        assert_solves(robot.mass_matrix(pin.randomConfiguration(robot.model)), parents, rng)


def test_a_chain_fits_any_symmetric_positive_definite_matrix():
    rng = np.random.default_rng(2)
    Q, _ = np.linalg.qr(rng.normal(size=(9, 9)))
    assert_solves(Q @ np.diag(rng.uniform(0.1, 5.0, 9)) @ Q.T, chain_parents(9), rng)


def test_a_matrix_that_is_not_positive_definite_is_refused():
    rng = np.random.default_rng(3)
    parents = random_tree(rng, 12)
    A = random_spd(rng, parents)
    lam = np.linalg.eigvalsh(A)
    for shift, positive in ((lam[0] * (1 - 1e-9), True), (lam[0] * (1 + 1e-9), False)):
        x, ok = tree_solve(A - shift * np.eye(12), parents, 0.0, np.ones(12))
        assert ok == positive
        assert np.all(np.isfinite(x)) == positive  # a refused factor does not solve


def test_the_inertia_test_says_whether_an_eigenvalue_exceeds_a_bound():
    rng = np.random.default_rng(4)
    parents = random_tree(rng, 15)
    n = len(parents)
    Z, g = np.zeros((n, n)), np.zeros(n)
    for _ in range(20):
        P = random_spd(rng, parents) - 2.0 * np.eye(n)  # indefinite
        for scale in (0.5, -0.5):
            top = np.linalg.eigvalsh(2 * scale * P)[-1]
            assert linalg._may_exceed(P, scale, parents, top * (1 - 1e-9), Z, g)
            assert not linalg._may_exceed(P, scale, parents, top * (1 + 1e-9), Z, g)


def test_the_observer_takes_the_controllers_tree_and_a_standalone_one_a_chain(robot):
    ctrl = absmc.make_controller("ndo_absmc", robot, absmc.Gains.for_robot(robot))
    parents = tree_parents(robot.model)
    np.testing.assert_array_equal(ctrl.state.parents, parents)
    ctrl.reset(robot.q_home)
    np.testing.assert_array_equal(ctrl.observer.state.parents, parents)
    alone = absmc.NonlinearDisturbanceObserver(100.0, 1e-3)
    alone.reset(robot.nv)
    np.testing.assert_array_equal(alone.state.parents, chain_parents(robot.nv))


def _run(robot, duration):
    """A run from rest about q_home with the library's ndo_absmc, and the plain version."""
    reference = absmc.SinusoidReference(np.full(robot.nv, 0.2), 0.35 * np.pi,
                                        center=robot.q_home)
    gains = absmc.Gains.for_robot(robot)
    kw = dict(duration=duration, q0=robot.q_home, substeps=1)
    ctrl = absmc.make_controller("ndo_absmc", robot, gains)
    return ctrl, absmc.simulate(ctrl, reference, **kw), ref.simulate(
        "ndo_absmc", robot, gains, reference, **kw)


def test_a_run_has_the_plain_versions_numbers_and_sups(robot):
    ctrl, lib, plain = _run(robot, 0.3)
    assert ctrl.path.name == "native"
    for name in ("q", "v", "tau", "d_hat", "D_hat"):
        scale = max(1.0, np.abs(plain[name]).max())
        np.testing.assert_allclose(getattr(lib, name), plain[name], rtol=0,
                                   atol=1e-10 * scale, err_msg=name)
    # the sups are the exact eigenvalues of every checked sample (one in 10), to rounding
    model, data = robot.model, robot.model.createData()
    mdot = m_max = 0.0
    for q, v in zip(lib.q[::10], lib.v[::10], strict=True):
        C = pin.computeCoriolisMatrix(model, data, q, v)
        mdot = max(mdot, np.abs(np.linalg.eigvalsh(C + C.T)).max())
        m_max = max(m_max, np.linalg.eigvalsh(robot.mass_matrix(q))[-1])
    assert ctrl.observer.mdot_norm_sup == pytest.approx(mdot, rel=1e-12)
    assert ctrl.observer.m_max_sup == pytest.approx(m_max, rel=1e-12)
    assert plain["mdot_norm_sup"] == pytest.approx(mdot, rel=1e-12)
    assert ctrl.observer.state.eigenproblems_solved < len(lib.q[::10])  # most were skipped


def test_both_paths_compute_the_same_run_on_a_branching_tree(robot, monkeypatch):
    _, native, _ = _run(robot, 0.1)
    monkeypatch.setenv("ABSMC_NATIVE", "0")
    ctrl, bindings, _ = _run(robot.copy(), 0.1)
    assert ctrl.path.name == "bindings"
    for name in ("q", "v", "tau", "d_hat", "D_hat"):
        np.testing.assert_allclose(getattr(bindings, name), getattr(native, name), rtol=0,
                                   atol=1e-12 * max(1.0, np.abs(getattr(native, name)).max()))
