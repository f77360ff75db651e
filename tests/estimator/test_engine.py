"""The estimator engine on model-consistent synthetic data (independent of the simulator)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from estimator.engine import Engine, _store_bytes
from estimator.noise import DEFAULT_TUNING, EkfNoise
from estimator.problem import Grid, build_problem
from estimator.reference import FilterpyEngine
from model.params import ShearerParams
from model.plant import N_STATE
from model.shaping import DESIGNS, EVEN7
from tests.conftest import assert_close
from tests.estimator.synthetic import T0_NS, generate

SEED = 7
#: The synthetic forces are exactly steps plus harmonics: no broadband residual.
NOISE = dataclasses.replace(DEFAULT_TUNING, force_residual=(0.0,) * 8)


@pytest.fixture(scope="module")
def synthetic(params: ShearerParams):  # type: ignore[no-untyped-def]
    span, truth = generate(params, 14.0, SEED)
    grid = Grid(T0_NS + 10_000_000, 0.02, 690)
    return span, truth, grid


def truth_on_grid(truth: dict, grid: Grid) -> np.ndarray:
    idx = np.searchsorted(truth["t_ns"], grid.time_ns(np.arange(grid.n_steps)))
    return truth["y_f"][idx]


def chunks(span, grid, params, sizes=(200, 250)):  # type: ignore[no-untyped-def]
    bounds = [0, sizes[0], sizes[0] + sizes[1], grid.n_steps]
    return [build_problem(span, grid, a, b, stiction_speed=params.skids.stiction_speed)
            for a, b in itertools.pairwise(bounds)]


def _matches_filterpy(params: ShearerParams, synthetic, noise: EkfNoise):  # type: ignore[no-untyped-def]
    """Filter 120 steps with our engine and the filterpy reference on the same model and
    check they agree step for step (relative 1e-9); our engine, its result, the problem."""
    span, _, grid = synthetic
    short = Grid(grid.t0_ns, grid.dt, 120)
    prob = build_problem(span, short, 0, 120, stiction_speed=params.skids.stiction_speed)
    design = DESIGNS["harmonic7-step-normal"]
    ours = Engine(params, design, noise, short, params.strain.as_array(), gating=False)
    ref = FilterpyEngine(params, design, noise, short, params.strain.as_array())
    a = next(ours.filter(iter([prob])))
    b = next(ref.filter(iter([prob])))
    scale = np.abs(b.forces).max(axis=0)
    assert_close(a.forces / scale, b.forces / scale, rtol=0, atol=1e-9)
    assert_close(a.sigma, b.sigma, rtol=1e-9)
    assert_close(ours.Pff, ref.Pff, rtol=0, atol=1e-9 * np.abs(ref.Pff).max())
    assert_close(ours.xs, ref.xs, rtol=0, atol=1e-9 * np.abs(ref.xs).max())
    return ours, a, short, prob


def test_engine_matches_filterpy_step_for_step(params: ShearerParams, synthetic) -> None:  # type: ignore[no-untyped-def]
    _matches_filterpy(params, synthetic, NOISE)


def test_pick_lines_are_shaping_states_of_their_forces(params: ShearerParams,
                                                      synthetic) -> None:  # type: ignore[no-untyped-def]
    """EkfNoise.pick_lines adds the drum's pick orders (16, 34, 36) to the flagged forces
    as ordinary Fourier states walking at pick_density; the engine still matches the
    filterpy reference step for step (relative 1e-9)."""
    span, _, grid = synthetic
    short = Grid(grid.t0_ns, grid.dt, 60)
    prob = build_problem(span, short, 0, 60, stiction_speed=params.skids.stiction_speed)
    design = DESIGNS["harmonic7-step-normal"]
    noise = dataclasses.replace(NOISE, pick_lines=(False,) * 4 + (True, True) + (False,) * 2,
                                pick_density=7.0)
    ours = Engine(params, design, noise, short, params.strain.as_array(), gating=False)
    assert ours.n_f == design.n_states + 2 * 2 * 3
    assert ours.design.orders[4] == (*EVEN7, 16, 34, 36)
    assert ours.design.orders[2] == EVEN7
    picks = np.isin(ours.order_of, (16, 34, 36))
    assert set(ours.force_of[picks]) == {4, 5}
    assert_close(ours.q_f[picks], 7.0 ** 2, rtol=1e-15)
    ref = FilterpyEngine(params, design, noise, short, params.strain.as_array())
    a = next(ours.filter(iter([prob])))
    b = next(ref.filter(iter([prob])))
    scale = np.abs(b.forces).max(axis=0)
    assert_close(a.forces / scale, b.forces / scale, rtol=0, atol=1e-9)
    assert_close(ours.xs, ref.xs, rtol=0, atol=1e-9 * np.abs(ref.xs).max())


def test_chunks_of_a_log_filter_as_the_whole(params: ShearerParams, synthetic) -> None:  # type: ignore[no-untyped-def]
    # The transition into a chunk's first step starts from the step before it, so the
    # chunking (60 s in `shearer estimate`, 256 steps in the smoother's passes) leaves
    # the estimate as it is but for each chunk's own plant noise (Qc_p at its middle
    # step): up to 1e-5 of the forces' scale here, with the known inputs' datasheet
    # noise (0.75 % of full scale, physics.md) in that plant noise. When that transition
    # took the chunk's last step's inputs instead, it kicked the forces by 3 % at every
    # chunk.
    span, _, grid = synthetic
    design = DESIGNS["harmonic7-step-normal"]

    def filtered(probs: list) -> np.ndarray:  # type: ignore[type-arg]
        eng = Engine(params, design, NOISE, grid, params.strain.as_array(), gating=False)
        return np.concatenate([o.forces for o in eng.filter(iter(probs))])

    whole = filtered([build_problem(span, grid, 0, grid.n_steps,
                                    stiction_speed=params.skids.stiction_speed)])
    parts = filtered(chunks(span, grid, params))
    scale = np.abs(whole).max(axis=0)
    assert_close(parts / scale, whole / scale, rtol=0, atol=3e-5)


def test_recovers_known_forces_filter_and_smoother(params: ShearerParams, synthetic) -> None:  # type: ignore[no-untyped-def]
    span, truth, grid = synthetic
    probs = chunks(span, grid, params)
    eng = Engine(params, DESIGNS["harmonic7"], NOISE, grid, params.strain.as_array())
    res = list(eng.smooth(lambda i: probs[i], len(probs)))[::-1]
    filt = np.concatenate([r[0].forces for r in res])
    smooth = np.concatenate([r[1].forces for r in res])
    sig_s = np.concatenate([r[1].sigma for r in res])
    yt = truth_on_grid(truth, grid)
    ss = slice(200, 650)                       # past the start-up transient
    mean = np.abs(yt[ss].mean(axis=0))
    # Bars for the datasheet noise of the known inputs (drive torques, haulage forces,
    # cylinder moments 0.75 % of full scale, physics.md): worst filter RMSE 3.0 % (F_yl),
    # smoother 2.3 %, worst |mean error| over these 9 s 0.36 % (F_yr).
    for est, limit in ((filt, 3.5), (smooth, 2.75)):
        err = est[ss] - yt[ss]
        bias = 100 * np.abs(err.mean(axis=0)) / mean
        rmse = 100 * np.sqrt((err ** 2).mean(axis=0)) / mean
        assert (bias < 0.5).all(), bias
        assert (rmse < limit).all(), rmse
    rmse_f = np.sqrt(((filt[ss] - yt[ss]) ** 2).mean(axis=0))
    rmse_s = np.sqrt(((smooth[ss] - yt[ss]) ** 2).mean(axis=0))
    assert (rmse_s < rmse_f).all(), rmse_s / rmse_f
    # The smoother's sigma is calibrated: RMSE / mean sigma within [0.6, 1.6].
    ratio = rmse_s / sig_s[ss].mean(axis=0)
    assert ((ratio > 0.6) & (ratio < 1.6)).all(), ratio


def test_smoother_filtering_again_from_checkpoints_equals_kept_stores(  # type: ignore[no-untyped-def]
        params: ShearerParams, synthetic) -> None:
    # The smoother keeps the forward pass's stores for the grid's last store_budget bytes
    # of steps and filters the earlier segments again from checkpoints (state,
    # covariance, gating runs): all kept, none kept and a mix must agree exactly.
    span, _, grid = synthetic
    probs = chunks(span, grid, params)
    design = DESIGNS["harmonic7-step-normal"]

    def smoothed(budget: int) -> list[np.ndarray]:
        eng = Engine(params, design, NOISE, grid, params.strain.as_array(), segment=64,
                     store_budget=budget)
        res = list(eng.smooth(lambda i: probs[i], len(probs)))[::-1]
        return [np.concatenate([getattr(r[k], f) for r in res])
                for k in (0, 1) for f in ("forces", "sigma", "nis", "rows", "gated")]

    per_step = _store_bytes(N_STATE + design.n_states, design.n_states)
    kept = smoothed(2**40)
    for budget in (0, 300 * per_step):
        for a, b in zip(kept, smoothed(budget), strict=True):
            np.testing.assert_array_equal(a, b)


def test_smoother_reads_only_what_the_forward_pass_stored(  # type: ignore[no-untyped-def]
        params: ShearerParams, synthetic, monkeypatch: pytest.MonkeyPatch) -> None:
    """The stores are not zeroed: filled with garbage (NaN, row counts past the rows
    stored) before the forward pass, they give the same smoothed estimates."""
    import estimator.engine

    span, _, grid = synthetic
    probs = chunks(span, grid, params)
    design = DESIGNS["harmonic7-step-normal"]
    empty = estimator.engine._empty_store

    def smoothed() -> list[np.ndarray]:
        eng = Engine(params, design, NOISE, grid, params.strain.as_array(), segment=64,
                     store_budget=300 * _store_bytes(N_STATE + design.n_states,
                                                     design.n_states))
        res = list(eng.smooth(lambda i: probs[i], len(probs)))[::-1]
        return [np.concatenate([getattr(r[1], f) for r in res]) for f in ("forces", "sigma")]

    def garbage(n: int, n_f: int, length: int = 1) -> dict[str, np.ndarray]:
        st = empty(n, n_f, length)
        for k, v in st.items():
            v.fill(24 if k == "m" else np.nan)
        return st

    clean = smoothed()
    assert all(np.isfinite(a).all() for a in clean)
    monkeypatch.setattr(estimator.engine, "_empty_store", garbage)
    for a, b in zip(clean, smoothed(), strict=True):
        np.testing.assert_array_equal(a, b)


def test_internal_model_principle_orders_the_designs(params: ShearerParams, synthetic) -> None:  # type: ignore[no-untyped-def]
    """Richer shaping filters (a replica of the forces' structure) track better."""
    span, truth, grid = synthetic
    prob = build_problem(span, grid, 0, grid.n_steps, stiction_speed=params.skids.stiction_speed)
    yt = truth_on_grid(truth, grid)
    ss = slice(200, 650)
    rmse = {}
    for name in ("step", "offset-sine", "harmonic7"):
        eng = Engine(params, DESIGNS[name], NOISE, grid, params.strain.as_array())
        out = next(eng.filter(iter([prob])))
        err = out.forces[ss, 2:] - yt[ss, 2:]          # the six cutting loads
        rmse[name] = float(np.mean(np.sqrt((err ** 2).mean(axis=0)) / np.abs(yt[ss, 2:].mean(0))))
    assert rmse["step"] > rmse["offset-sine"] > rmse["harmonic7"], rmse


def test_covariance_stays_symmetric_positive_definite(params: ShearerParams, synthetic) -> None:  # type: ignore[no-untyped-def]
    span, _, grid = synthetic
    prob = build_problem(span, grid, 0, 300, stiction_speed=params.skids.stiction_speed)
    eng = Engine(params, DESIGNS["harmonic7-step-normal"], NOISE, grid,
                 params.strain.as_array())
    next(eng.filter(iter([prob])))
    P = np.block([[eng.Ppp, eng.Ppf], [eng.Ppf.T, eng.Pff]])
    assert_close(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max())
    assert np.linalg.eigvalsh(P).min() > 0


def test_problem_assigns_samples_to_nearest_step_and_drops_nan(  # type: ignore[no-untyped-def]
        params: ShearerParams, synthetic) -> None:
    span, _, grid = synthetic
    strain = dict(span["/strain"])
    z = strain["chassis_microstrain"].copy()
    z[[10, 20, 30]] = np.nan
    strain["chassis_microstrain"] = z
    damaged = dict(span)
    damaged["/strain"] = strain
    prob = build_problem(damaged, grid, 0, 100, stiction_speed=params.skids.stiction_speed)
    assert prob.dropped_nan == {"/strain": 3}
    assert np.abs(prob.obs_tau).max() <= 0.5 * grid.dt + 1e-12
    assert np.isfinite(prob.obs_z).all()


def test_averaged_rows_are_the_mean_of_the_samples_rows() -> None:
    # The per-channel row averages the basis and its integral over the samples' times;
    # the fast path (harmonics averaged per drum and order) must equal the direct mean of
    # basis() and basis_integral() per sample and state (rel. 1e-12), including the
    # small-angle branch (tau = 0, drum at rest).
    from estimator import _kernels as K
    from model.shaping import FORCE_DRUM, get_design

    force_of, order_of, kind_of, _ = get_design("harmonic7-odd").layout()
    drum_of = np.array(FORCE_DRUM, dtype=np.int64)
    rng = np.random.default_rng(5)
    for omega in (np.array([4.65, 4.4]), np.array([0.0, 4.65])):
        theta = rng.uniform(-np.pi, np.pi, 2)
        taus = np.concatenate([[0.0], rng.uniform(-0.01, 0.01, 4)])
        hbar = np.empty(force_of.size)
        jbar = np.empty(force_of.size)
        tbar = K.averaged_rows(theta, omega, taus, taus.size, force_of, order_of, kind_of,
                               drum_of, hbar, jbar,
                               K.rows_work(force_of, order_of, kind_of, drum_of))
        assert tbar == pytest.approx(taus.mean(), rel=1e-12, abs=1e-15)
        for s in range(force_of.size):
            d = drum_of[force_of[s]]
            h = [K.basis(theta[d] + omega[d] * t, order_of[s], kind_of[s]) for t in taus]
            j = [K.basis_integral(theta[d], omega[d], t, order_of[s], kind_of[s])
                 for t in taus]
            assert hbar[s] == pytest.approx(np.mean(h), rel=1e-12, abs=1e-14)
            assert jbar[s] == pytest.approx(np.mean(j), rel=1e-9, abs=1e-14)


@pytest.mark.parametrize("gating", [True, False])
def test_gates_are_the_chi2_quantiles_of_each_row_count(params: ShearerParams,
                                                        gating: bool) -> None:
    from scipy.stats import chi2

    grid = Grid(T0_NS, 0.02, 10)
    eng = Engine(params, DESIGNS["harmonic7"], NOISE, grid, params.strain.as_array(),
                 gating=gating)
    p = NOISE.gate_probability
    want = [np.inf] + [float(chi2.isf(p, m)) if gating else np.inf for m in range(1, 25)]
    np.testing.assert_array_equal(eng.gate, want)


def test_common_step_noise_is_a_shared_walk_along_the_levels() -> None:
    """EkfNoise.step_common: each drum's (F_y, T_c) step block becomes
    (1 - rho) diag(q) + rho sum(q) u u^T with u along the steps' levels (faded below
    the floor); it keeps the block's trace, is positive semidefinite, and is nothing at
    rho = 0."""
    from estimator._kernels import common_step_noise

    q_f = np.array([4.0e6, 1.0e6, 2.0e6, 3.0e6, 5.0e6])
    x_f = np.array([-1.7e4, 9.0, 2.5e4, 4.3e4, -5.0e4])
    idx = np.array([[0, 2], [3, 4]], dtype=np.int64)
    Qd = np.full((2, 2, 2), np.nan)
    assert not common_step_noise(x_f, q_f, idx, np.array([0.0, 2e3]), Qd)
    assert np.isnan(Qd).all()
    rho = 0.95
    assert common_step_noise(x_f, q_f, idx, np.array([rho, 2e3]), Qd)
    for g in range(2):
        q = q_f[idx[g]]
        block = np.diag(q) + Qd[g]
        m = x_f[idx[g]]
        u = m / np.sqrt(m @ m + 2e3 ** 2)
        assert_close(block, (1 - rho) * np.diag(q) + rho * q.sum() * np.outer(u, u),
                     rtol=1e-12)
        assert np.trace(block) <= q.sum() * (1 + 1e-12)
        assert np.linalg.eigvalsh(block).min() > 0
        assert np.sign(block[0, 1]) == np.sign(m[0] * m[1])


def test_common_step_noise_matches_filterpy_step_for_step(params: ShearerParams,
                                                          synthetic) -> None:  # type: ignore[no-untyped-def]
    """With step_common the drums' F_y, T_c steps walk together; the engine still matches
    the filterpy reference step for step (relative 1e-9), and the filter differs from
    the independent walks'."""
    ours, a, short, prob = _matches_filterpy(params, synthetic,
                                             dataclasses.replace(NOISE, step_common=0.9))
    assert (ours.common_idx >= 0).all()
    assert set(ours.force_of[ours.common_idx.ravel()]) == {4, 5, 6, 7}
    assert (ours.kind_of[ours.common_idx.ravel()] == 0).all()
    design = DESIGNS["harmonic7-step-normal"]
    plain = Engine(params, design, NOISE, short, params.strain.as_array(), gating=False)
    c = next(plain.filter(iter([prob])))
    assert np.abs(ours.Pff - plain.Pff).max() > 1e-6 * np.abs(plain.Pff).max()
    assert np.abs(a.forces - c.forces).max() > 0


@pytest.mark.parametrize("design", ["harmonic7-step-normal", "harmonic7"])
def test_covariance_stays_exactly_symmetric_over_a_log(params: ShearerParams, synthetic,  # type: ignore[no-untyped-def]
                                                       design: str) -> None:
    # Every step's prediction, common-mode step noise and downdate keep P symmetric by
    # construction (one triangle computed, mirrored), whatever the BLAS kernel: nothing
    # symmetrises it afterwards.
    span, _, grid = synthetic
    eng = Engine(params, DESIGNS[design], DEFAULT_TUNING, grid, params.strain.as_array())
    for _ in eng.filter(iter(chunks(span, grid, params))):
        assert np.array_equal(eng.P, eng.P.T)
    assert np.isfinite(eng.P).all()
