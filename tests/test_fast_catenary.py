"""The modal catenary (catenary_fmu/modal.py, `model = "modal"`): the full model's answers, faster.

Physics checks on small lines (a few spans of the EN 50318:2002 design) and the accuracy of every
EN 50367 statistic against the full model on short runs; the full accuracy table on the long
cases is docs/scripts/fast_catenary_accuracy.py -> docs/fast_catenary.md. No timing here
(benchmarks/fast_catenary.py)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from catenary_fmu.core import CatenaryConfigError, CatenaryStepper, create_catenary
from catenary_fmu.eigen import EigenError, eigenmodes, half_bandwidth
from drive import direct_and_in_process, direct_run, drive_moving_force
from orchestrator.analysis.evaluation import evaluate

from tolerances import (EIGENVALUE_REL, EIGENVECTOR_RESIDUAL, MODAL_ALL_MODES_ABS_M,
                        MODAL_STATIC_ABS_M, assert_within_fast_acceptance)



def _line(tmp_path_factory, spans: int) -> str:
    path = tmp_path_factory.mktemp("lines") / f"en50318-{spans}-spans.toml"
    path.write_text(f'[line]\nextends = "en50318-2002"\nname = "short-{spans}"\n'
                    f'[spans]\ncount = {spans}\n')
    return str(path)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A mode cache of this module's own (the user's cache is not touched)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("OCL_COSIM_CACHE", str(tmp_path_factory.mktemp("cache")))
    yield
    mp.undo()


@pytest.fixture(scope="module")
def two_spans(tmp_path_factory):
    return _line(tmp_path_factory, 2)


@pytest.fixture(scope="module")
def four_spans(tmp_path_factory):
    return _line(tmp_path_factory, 4)


def _drive(dyn, n=400, x0=20.0):
    return drive_moving_force(dyn, n, x0)


def test_every_mode_kept_is_the_full_model(cache, two_spans):
    cfg = {"line": two_spans, "element_length_m": 2.0}
    full = create_catenary(cfg)
    modal = create_catenary({**cfg, "model": "modal", "modal_cutoff_hz": 1e9})
    assert modal.n_modes == full.n_dofs
    a, b = _drive(full), _drive(modal)
    assert a[:, -1].max() >= 1  # droppers did go slack
    np.testing.assert_array_equal(a[:, -1], b[:, -1])
    np.testing.assert_allclose(b[:, :-1], a[:, :-1], rtol=0, atol=MODAL_ALL_MODES_ABS_M)


def test_static_start_matches_the_full_model(cache, four_spans):
    cfg = {"line": four_spans, "element_length_m": 1.0}
    full, modal = create_catenary(cfg), create_catenary({**cfg, "model": "modal"})
    x, f = np.array([95.0, 150.0]), np.array([120.0, 150.0])
    full.initialize(x, f)
    modal.initialize(x, f)
    np.testing.assert_allclose(modal.wire_height(x), full.wire_height(x), atol=MODAL_STATIC_ABS_M)
    np.testing.assert_allclose(modal.support_uplift(), full.support_uplift(),
                               atol=MODAL_STATIC_ABS_M)
    np.testing.assert_array_equal(modal.slack, full.slack)


@pytest.fixture(scope="module")
def pencil(cache, two_spans):
    """A two-span line's (K, M) with 2 m elements, the modes up to 60 Hz from dense LAPACK."""
    dyn = create_catenary({"line": two_spans, "element_length_m": 2.0})
    K, M = dyn.K, dyn.M
    top = (2 * np.pi * 60.0) ** 2
    ref = scipy.linalg.eigh(K.toarray(), M.toarray(), eigvals_only=True,
                            subset_by_value=(-np.inf, top))
    return K, M, top, ref


def _assert_modes(K, M, lam, Phi, ref):
    assert lam.size == ref.size
    np.testing.assert_allclose(lam, ref, rtol=EIGENVALUE_REL)
    np.testing.assert_allclose(Phi.T @ (M @ Phi), np.eye(lam.size), atol=1e-8)
    KP = K @ Phi  # each a mode: K phi = lambda M phi
    residual = np.linalg.norm(KP - (M @ Phi) * lam, axis=0) / np.linalg.norm(KP, axis=0)
    assert residual.max() <= EIGENVECTOR_RESIDUAL


@pytest.mark.parametrize("method", ["sliced", "banded"])
def test_eigensolvers_find_every_mode_below_the_cut_off(pencil, method):
    K, M, top, ref = pencil
    calls = []
    lam, Phi = eigenmodes(K, M, top, method=method, slice_modes=40,  # sliced: several slices
                          report=lambda *a, **k: calls.append((a, k)))
    _assert_modes(K, M, lam, Phi, ref)
    # progress as the modes come: counts up to all of them, the last at the top eigenvalue
    if method == "banded":  # first the eigenvalues (the phase that has no progress of its own)
        (top_found, count), kwargs = calls[0]
        assert (count, kwargs) == (lam.size, {"shapes_next": True})
        assert top_found == pytest.approx(lam[-1], rel=EIGENVALUE_REL)
        calls = calls[1:]
    counts = [a[1] for a, _ in calls]
    assert counts == sorted(counts) and counts[-1] == lam.size
    assert calls[-1][0][0] >= lam[-1] * (1 - EIGENVALUE_REL)


def test_the_banded_solver_is_chosen_for_the_line_and_the_sliced_one_otherwise(pencil,
                                                                              monkeypatch):
    """The line's numbering keeps the pencil banded (the banded solver's case); the same pencil
    with its DOFs shuffled is not banded, and the solver chosen for it (sliced) finds the same
    modes, as it does where LAPACK's banded routines cannot be reached."""
    import catenary_fmu.eigen as eigen

    K, M, top, ref = pencil
    assert half_bandwidth(K, M) <= eigen.BANDED_MAX_KD
    chosen = []
    for name in ("banded_eigenmodes", "sliced_eigenmodes"):
        real = getattr(eigen, name)
        monkeypatch.setattr(eigen, name, lambda *a, _r=real, _n=name, **k: (chosen.append(_n),
                                                                            _r(*a, **k))[1])
    _assert_modes(K, M, *eigenmodes(K, M, top, dense_max_dofs=0), ref)
    perm = np.random.default_rng(1).permutation(K.shape[0])
    Kp, Mp = K[perm][:, perm], M[perm][:, perm]
    assert half_bandwidth(Kp, Mp) > eigen.BANDED_MAX_KD
    _assert_modes(Kp, Mp, *eigenmodes(Kp, Mp, top, dense_max_dofs=0, slice_modes=40), ref)
    monkeypatch.setattr(eigen, "_banded_routines", lambda: None)
    _assert_modes(K, M, *eigenmodes(K, M, top, dense_max_dofs=0, slice_modes=40), ref)
    assert chosen == ["banded_eigenmodes", "sliced_eigenmodes", "sliced_eigenmodes"]


def test_the_banded_solvers_modes_do_not_depend_on_its_threads(pencil, monkeypatch):
    """The inverse iteration runs on OCL_COSIM_THREADS threads (each cluster of modes from its
    own start vectors): 1 and 3 threads give the same modes bit for bit, and scipy's LAPACK
    wrappers (where the ctypes pointers cannot be had) the same modes to round-off."""
    import catenary_fmu.eigen as eigen

    K, M, top, ref = pencil
    got = {}
    for count in ("1", "3"):
        monkeypatch.setenv("OCL_COSIM_THREADS", count)
        assert eigen.threads() == int(count)
        got[count] = eigenmodes(K, M, top, method="banded")
    assert np.array_equal(got["1"][0], got["3"][0]) and np.array_equal(got["1"][1], got["3"][1])
    _assert_modes(K, M, *got["3"], ref)
    real = eigen._banded_routines()
    monkeypatch.setattr(eigen, "_banded_routines",
                        lambda: {k: v for k, v in real.items() if not k.startswith("dgbtr")})
    lam, Phi = eigenmodes(K, M, top, method="banded")
    np.testing.assert_allclose(lam, got["1"][0], rtol=1e-12)
    signs = np.sign(np.sum(Phi * got["1"][1], axis=0))  # a mode's sign is arbitrary
    np.testing.assert_allclose(Phi * signs, got["1"][1], atol=1e-9)
    monkeypatch.setenv("OCL_COSIM_THREADS", "two")
    with pytest.raises(EigenError, match="OCL_COSIM_THREADS: expected a whole number"):
        eigen.threads()
    monkeypatch.delenv("OCL_COSIM_THREADS")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")  # pinned for a measurement: one thread
    assert eigen.threads() == 1


def _lower_band(A, kd):
    import scipy.sparse as sp

    A = sp.coo_matrix(A)
    lo = A.row >= A.col
    ab = np.zeros((kd + 1, A.shape[0]), order="F")
    np.add.at(ab, (A.row[lo] - A.col[lo], A.col[lo]), A.data[lo])
    return ab


@pytest.mark.skipif(not __import__("catenary_fmu.modal_kernels").modal_kernels.INSTALLED,
                    reason="numba not installed: the LU path only")
def test_the_compiled_ldlt_solves_the_shifted_pencil_and_reports_breakdown_and_growth(pencil):
    """eigen_numba.py: L D L^T of K - shift M solves (K - shift M) x = b to the dense solve's
    accuracy at shifts below, inside and above the spectrum; its inertia (negative pivots) is
    the number of eigenvalues below the shift (Sylvester); its growth is the documented ratio;
    an exactly zero pivot is reported by its index."""
    from catenary_fmu import modal_kernels

    assert modal_kernels.load("eigen")
    K, M, top, ref = pencil
    kd = half_bandwidth(K, M)
    KL, ML = _lower_band(K, kd), _lower_band(M, kd)
    n = K.shape[0]
    L, d = np.empty_like(KL, order="F"), np.empty(n)
    b = np.random.default_rng(7).standard_normal(n)
    for shift in (0.5 * ref[0], 0.5 * (ref[40] + ref[41]), 2.0 * ref[-1]):
        info, growth = modal_kernels.ldlt_factor(KL, ML, shift, L, d)
        assert info == 0
        A = (K - shift * M).toarray()
        x = modal_kernels.ldlt_solve(L, d, b.copy())
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=0,
                                   atol=1e-9 * np.abs(np.linalg.solve(A, b)).max())
        assert int((d < 0).sum()) == int((ref < shift).sum()) or shift > ref[-1]
        Lfull = np.eye(n)
        for r in range(1, kd + 1):
            Lfull[np.arange(r, n), np.arange(n - r)] = L[r, :n - r]
        expected = np.max(np.abs(d) * np.maximum(1.0, (Lfull ** 2).max(axis=0))) / np.abs(A).max()
        assert growth == pytest.approx(expected, rel=1e-12)
    shift = K[0, 0] / M[0, 0]  # the first pivot exactly zero
    assert (K[0, 0] - shift * M[0, 0]) == 0.0
    assert modal_kernels.ldlt_factor(KL, ML, shift, L, d)[0] == 1


@pytest.mark.skipif(not __import__("catenary_fmu.modal_kernels").modal_kernels.INSTALLED,
                    reason="numba not installed: the LU path only")
def test_the_inverse_iteration_on_ldlt_gives_the_lu_paths_modes(pencil, monkeypatch):
    """The inverse iteration's factorisations as the compiled LDL^T (numba) or LAPACK's pivoted
    LU (OCL_COSIM_NUMBA=0, and numba absent): the same modes to round-off (eigenvalues 1e-10,
    each shape up to its arbitrary sign), every residual within the solver's tolerance; with
    the growth limit at zero every shift falls back to the LU, with the same modes."""
    import catenary_fmu.eigen as eigen

    K, M, top, ref = pencil
    made = []
    real = eigen._band_factors
    monkeypatch.setattr(eigen, "_band_factors", lambda *a: (made.extend(real(*a)), made)[1])
    lam, Phi = eigenmodes(K, M, top, method="banded")
    assert made and all(isinstance(f, eigen._BandLDLT) for f in made)
    assert sum(f.ldlt for f in made) >= lam.size // 2
    _assert_modes(K, M, lam, Phi, ref)
    assert eigen.mode_residuals(K, M, lam, Phi).max() <= eigen.RESIDUAL_TOL
    monkeypatch.setenv("OCL_COSIM_NUMBA", "0")
    made.clear()
    lam0, Phi0 = eigenmodes(K, M, top, method="banded")
    assert made and not any(isinstance(f, eigen._BandLDLT) for f in made)
    np.testing.assert_allclose(lam, lam0, rtol=1e-10)
    overlap = np.abs(np.einsum("ij,ij->j", Phi0, M @ Phi))  # 1 for the same mode, any sign
    np.testing.assert_allclose(overlap, 1.0, rtol=0, atol=1e-10)
    monkeypatch.delenv("OCL_COSIM_NUMBA")
    monkeypatch.setattr(eigen, "LDLT_GROWTH_MAX", 0.0)
    made.clear()
    lam1, Phi1 = eigenmodes(K, M, top, method="banded")
    assert sum(f.ldlt for f in made) == 0 and sum(f.lu for f in made) >= lam.size
    assert np.array_equal(lam1, lam0) and np.array_equal(Phi1, Phi0)


def test_the_banded_solver_separates_exactly_repeated_modes(pencil):
    """Two identical lines side by side, uncoupled: every eigenvalue twice (no gap at all
    inside each pair), which inverse iteration alone cannot tell apart; the cluster's
    orthogonalisation and Rayleigh-Ritz give two M-orthonormal modes for each."""
    import scipy.sparse as sp

    K, M, top, ref = pencil
    K2, M2 = sp.block_diag([K, K]).tocsr(), sp.block_diag([M, M]).tocsr()
    _assert_modes(K2, M2, *eigenmodes(K2, M2, top, method="banded"), np.repeat(ref, 2))


def test_the_banded_solver_iterates_again_and_then_names_a_mode_it_cannot_have(pencil,
                                                                             monkeypatch):
    """A mode whose backward error misses the tolerance is iterated again (here every mode, as
    the tolerance is set beyond reach), and the solver then stops with the mode named instead
    of returning it."""
    import catenary_fmu.eigen as eigen

    K, M, top, _ = pencil
    rounds = []
    real = eigen.mode_residuals
    monkeypatch.setattr(eigen, "mode_residuals",
                        lambda *a, **k: (rounds.append(1), real(*a, **k))[1])
    monkeypatch.setattr(eigen, "RESIDUAL_TOL", 0.0)
    with pytest.raises(EigenError, match=r"could not resolve the mode at [0-9.]+ Hz"):
        eigenmodes(K, M, top, method="banded")
    assert len(rounds) == eigen.MAX_EXTRA_ROUNDS + 1


def test_the_banded_solver_refuses_a_pencil_that_is_not_a_held_structure(pencil):
    K, M, top, _ = pencil
    with pytest.raises(EigenError, match="mass matrix is not positive definite"):
        eigenmodes(K, -M, top, method="banded")
    with pytest.raises(EigenError, match="zero or negative stiffness"):
        eigenmodes(K - 1e3 * M, M, top, method="banded")


def test_modes_are_cached_and_give_the_same_numbers(cache, four_spans):
    cfg = {"line": four_spans, "element_length_m": 1.0, "model": "modal"}
    first, second = create_catenary(cfg), create_catenary(cfg)
    assert second.mode_source.startswith("cache")
    np.testing.assert_array_equal(_drive(first, n=50), _drive(second, n=50))
    other = create_catenary({**cfg, "modal_cutoff_hz": 60.0})
    assert other.n_modes < first.n_modes


def test_state_round_trip_through_the_stepper(cache, four_spans):
    stepper = CatenaryStepper(create_catenary({"line": four_spans, "element_length_m": 1.0,
                                               "model": "modal"}), 2)
    stepper.initialize([60.0, 10.0], [120.0, 0.0], [80.0, 80.0])
    for _ in range(20):
        stepper.do_step(1e-3, stepper._x, [80.0, 80.0], [125.0, 0.0], [0.0, 0.0])
    saved = stepper.get_state()
    h, up = stepper.wire_height.copy(), stepper.support_uplift().copy()
    for _ in range(5):
        stepper.do_step(1e-3, stepper._x, [80.0, 80.0], [140.0, 0.0], [0.0, 0.0])
    stepper.set_state(saved)
    np.testing.assert_array_equal(stepper.wire_height, h)
    np.testing.assert_array_equal(stepper.support_uplift(), up)


def test_model_key_is_checked():
    with pytest.raises(CatenaryConfigError, match="model"):
        create_catenary({"model": "fast"})
    with pytest.raises(CatenaryConfigError, match="modal_cutoff_hz"):
        create_catenary({"model": "modal", "modal_cutoff_hz": -1.0})


def _direct(line, extra, offsets=(0.0,), start=75.0, end=235.0):
    ts = direct_run({"line": line, "element_length_m": 1.0, **extra},
                    [{"preset": "en50318-2002", "offset_m": o} for o in offsets],
                    speed_m_s=300 / 3.6, start_m=start, end_m=end, time_step_s=1e-3)
    return ts, evaluate(ts, (3, 3), 20.0, 300 / 3.6)


@pytest.mark.parametrize("offsets", [(0.0,), (0.0, 40.0)], ids=["one", "two-pantographs"])
def test_every_statistic_within_the_acceptance(cache, four_spans, offsets):
    ts_full, full = _direct(four_spans, {}, offsets)
    ts_fast, fast = _direct(four_spans, {"model": "modal"}, offsets)
    assert_within_fast_acceptance(full, fast)


def test_state_survives_the_fmu_serialisation(cache, four_spans):
    """The FMU slave flattens the core state's dataclass fields into an npz archive and rebuilds
    a dynamics.CatenaryState from them (ocl_catenary_slave._get_fmu_state / _set_fmu_state):
    the modal state (with its last loads) must come back exactly."""
    import dataclasses
    import io

    from catenary_fmu.dynamics import CatenaryState

    dyn = create_catenary({"line": four_spans, "element_length_m": 1.0, "model": "modal"})
    _drive(dyn, n=30, x0=60.0)
    st = dyn.get_state()
    buffer = io.BytesIO()
    np.savez(buffer, **{f.name: np.asarray(getattr(st, f.name)) for f in dataclasses.fields(st)})
    with np.load(io.BytesIO(buffer.getvalue()), allow_pickle=False) as z:
        back = CatenaryState(**{k: (z[k].item() if z[k].ndim == 0 else z[k].copy())
                                for k in z.files})
    x = st.load_x
    h, up = dyn.wire_height(x), dyn.support_uplift()
    _drive(dyn, n=5, x0=100.0)
    dyn.set_state(back)
    np.testing.assert_array_equal(dyn.wire_height(x), h)
    np.testing.assert_array_equal(dyn.support_uplift(), up)


def test_the_scenario_selects_the_modal_catenary_for_every_driver(cache, four_spans, tmp_path):
    """`run.catenary_model = "modal"` reaches the core in the direct driver and the FMU's
    `model` parameter in the in-process driver (the FMU's own slave code): the same forces."""
    path = tmp_path / "modal.toml"
    path.write_text(f'[line]\nfile = "{four_spans}"\n[[pantograph]]\npreset = "en50318-2002"\n'
                    '[run]\nspeed_km_h = 300.0\nstart_m = 55.0\nend_m = 125.0\n'
                    'catenary_model = "modal"\n[evaluation]\nspans = [2, 2]\n')
    scenario, direct, in_process = direct_and_in_process(path)
    assert scenario.catenary["model"] == "modal"
    assert direct.ts.info["catenary"]["config"]["model"] == "modal"
    assert in_process.record["fmu_parameters"]["catenary"]["model"] == "modal"
    np.testing.assert_allclose(in_process.ts.contact_force_N, direct.ts.contact_force_N,
                               atol=1e-6)


@pytest.mark.parametrize("driver", ["fmu", "direct"])
def test_a_new_lines_eigen_analysis_is_shown_as_it_runs(four_spans, tmp_path, monkeypatch,
                                                         capsys, driver):
    """The first modal run of a line computes its modes (seconds to minutes): the command line
    says so while it runs, once, through the FMU (whose interpreter it shares) as directly;
    the FMU also hands the notes to its host's FMI log. A second run reads the cache: silent."""
    from orchestrator.cli import main
    from orchestrator.runs.fmus import fmu_dir

    monkeypatch.setenv("OCL_COSIM_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "modal.toml"
    path.write_text(f'[line]\nfile = "{four_spans}"\n[[pantograph]]\npreset = "en50318-2002"\n'
                    '[run]\nspeed_km_h = 300.0\nstart_m = 55.0\nend_m = 125.0\n'
                    'catenary_model = "modal"\n[evaluation]\nspans = [2, 2]\n')
    argv = ["run", str(path), "--driver", driver, "--out", str(tmp_path / "out"),
            "--fmu-dir", str(fmu_dir())]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert err.count("catenary: computing the line's modes up to 120 Hz") == 1, err
    assert f"kept in {tmp_path / 'cache' / 'modes'}" in err
    assert err.count("modal coordinates (the modes and the droppers' release shapes) in") == 1
    assert err.index("computing the line's modes") < err.index("100 %")  # before the stepping
    assert main(argv) == 0
    assert "computing the line's modes" not in capsys.readouterr().err


def test_the_catenary_fmu_hands_its_notes_to_the_hosts_log(four_spans, tmp_path, monkeypatch):
    """In a host that is not the command line (fmpy here, nothing set up for Python logging),
    the set-up's notes reach the FMI logger."""
    import logging

    from orchestrator.runs.fmus import fmu_dir, prepare_fmus
    from orchestrator.slaves.opening import open_slave

    monkeypatch.setenv("OCL_COSIM_CACHE", str(tmp_path / "cache"))
    notes = logging.getLogger("ocl_cosim.progress")
    monkeypatch.setattr(notes, "handlers", [])  # what the command line printed with: none
    fmus = prepare_fmus(fmu_dir(), 1)
    cat = open_slave(fmus["Catenary"], "catenary")
    try:
        cat.set_parameters({"line": four_spans, "model": "modal"})
        cat.enter_initialization(0.0)
        cat.get_real(["line_length"])  # the model is made when an output is first read
        said = "\n".join(cat.last_log_lines())
    finally:
        cat.terminate()
    assert "computing the line's modes up to 120 Hz" in said, said
    assert "modal coordinates (the modes and the droppers' release shapes) in" in said
