"""The modal catenary's fast step (catenary_fmu/modal.py) against the step it replaced
(catenary_fmu/modal_reference.py, the algorithm before issue 12's rewrite): the same numbers to
round-off over a few hundred steps with slackening droppers, one and two loads, loads near each
other, a load without end force, another rho_inf and a roll-back. No timing here
(benchmarks/modal_step.py)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from catenary_fmu.cache import PROGRESS_LOGGER
from catenary_fmu.catenary import MeshOptions
from catenary_fmu.core import CatenaryStepper
from catenary_fmu.dynamics import DynamicsOptions
from catenary_fmu.line import load_line
from catenary_fmu import modal_kernels
from catenary_fmu.modal import ModalCatenaryDynamics
from catenary_fmu.modal_reference import ReferenceModalCatenaryDynamics
from catenary_fmu.statics import form_find

from tolerances import MODAL_STEP_FORCE_ABS_N, MODAL_STEP_HEIGHT_ABS_M


@pytest.fixture(scope="module")
def statics(tmp_path_factory):
    """Three spans of the EN 50318:2002 line (1 m elements), form-found once; a mode cache of
    this module's own."""
    mp = pytest.MonkeyPatch()
    mp.setenv("OCL_COSIM_CACHE", str(tmp_path_factory.mktemp("cache")))
    path = tmp_path_factory.mktemp("lines") / "en50318-3-spans.toml"
    path.write_text('[line]\nextends = "en50318-2002"\nname = "short-3"\n[spans]\ncount = 3\n')
    yield form_find(load_line(str(path)), MeshOptions(element_length_m=1.0, dim=2))
    mp.undo()


KERNELS = [pytest.param(False, id="numpy"),
           pytest.param(True, id="numba", marks=pytest.mark.skipif(
               not modal_kernels.INSTALLED, reason="numba is not installed (the fast extra)"))]


def _pair(statics, kernels, rho_inf=1.0):
    """(fast, reference) from one form-found line; the fast step's numpy calls or its compiled
    kernels."""
    options = DynamicsOptions(rho_inf=rho_inf)
    fast = ModalCatenaryDynamics.from_statics(statics, options)
    fast.use_kernels = kernels
    return fast, ReferenceModalCatenaryDynamics.from_statics(statics, options)


def _forces(i, n):
    """End forces with a large swing (the droppers near the loads go slack and taut again)."""
    base = np.array([150.0 + 140.0 * np.sin(0.05 * i), 120.0 + 110.0 * np.cos(0.07 * i)])
    return base[:n]


def _outputs(dyn, x):
    return (np.concatenate([dyn.wire_height(x), dyn.support_uplift()]),
            dyn.wire_velocity(x), dyn.dropper_forces(), dyn.slack)


def _compare(fast, ref, x, record):
    (h_f, v_f, d_f, s_f), (h_r, v_r, d_r, s_r) = _outputs(fast, x), _outputs(ref, x)
    np.testing.assert_allclose(h_f, h_r, rtol=0, atol=MODAL_STEP_HEIGHT_ABS_M)
    np.testing.assert_allclose(v_f, v_r, rtol=0, atol=MODAL_STEP_HEIGHT_ABS_M / 1e-3)
    np.testing.assert_allclose(d_f, d_r, rtol=0, atol=MODAL_STEP_FORCE_ABS_N)
    np.testing.assert_array_equal(s_f, s_r)
    record.append(s_r.copy())


def _same_prediction(a, b, force_scale=300.0):
    """Heights w_free + G f and velocities v_free + H f alike for end forces f up to
    force_scale."""
    tol = MODAL_STEP_HEIGHT_ABS_M
    np.testing.assert_allclose(a.w_free, b.w_free, rtol=0, atol=tol)
    np.testing.assert_allclose(a.G * force_scale, b.G * force_scale, rtol=0, atol=tol)
    np.testing.assert_allclose(a.v_free, b.v_free, rtol=0, atol=tol / 1e-3)
    np.testing.assert_allclose(a.H * force_scale, b.H * force_scale, rtol=0, atol=tol / 1e-3)


def _exercised(record):
    """The run went through the slack branch with changing sets of slack droppers."""
    slack = np.array(record)
    changes = int(np.sum(np.any(slack[1:] != slack[:-1], axis=1)))
    assert slack.any(axis=1).mean() > 0.3 and changes >= 5, (slack.any(axis=1).mean(), changes)


@pytest.mark.parametrize("x0, speed, rho_inf", [
    ((40.0, 80.0), 83.3, 1.0),  # two pantographs 40 m apart, 300 km/h
    ((40.0,), 83.3, 1.0),  # one
    ((40.0, 41.3), 60.0, 1.0),  # two loads within one step's reach, in neighbouring elements
    ((40.0, 40.4), 60.0, 1.0),  # two loads in one element
    ((40.0, 80.0), 83.3, 0.8),  # numerical damping: a_f != 1 - a_f
], ids=["two-apart", "one", "two-near", "one-element", "rho-0.8"])
@pytest.mark.parametrize("kernels", KERNELS)
def test_step_gives_the_reference_numbers(statics, x0, speed, rho_inf, kernels):
    """step() (predict / commit with the active-set retries) as the direct driver uses it, and
    each step's prediction (w_free, G, v_free, H: what the master's contact solve reads)."""
    fast, ref = _pair(statics, kernels, rho_inf)
    dt, x = 1e-3, np.array(x0)
    f = _forces(0, x.size)
    for dyn in (fast, ref):
        dyn.initialize(x, f)
    record = []
    for i in range(1, 401):
        x1, f1 = x + speed * dt, _forces(i, x.size)
        _same_prediction(fast.predict(dt, x1, f, x), ref.predict(dt, x1, f, x))
        for dyn in (fast, ref):
            dyn.step(dt, x, x1, f, f1)
        _compare(fast, ref, x1, record)
        x, f = x1, f1
    _exercised(record)


@pytest.mark.parametrize("kernels", KERNELS)
def test_predictions_and_roll_back_give_the_reference_numbers(statics, kernels):
    """The FMU's pattern (CatenaryStepper): predictions with a slot that carries no force (its
    `loaded` false), refined with the likely end forces, committed or stepped again; the
    predictions' w_free, G, v_free, H compared every step; a roll-back (get_state / set_state)
    in the middle, after which the prediction is made from an equal, not the same, state."""
    fast, ref = _pair(statics, kernels)
    steppers = [CatenaryStepper(d, 2) for d in (fast, ref)]
    speed = np.array([83.3, 83.3])
    for s in steppers:
        s.initialize([40.0, 90.0], [150.0, 0.0], speed)
    record, saved = [], None
    for i in range(1, 301):
        f = np.array([150.0 + 140.0 * np.sin(0.05 * i), 0.0 if i < 150 else 90.0])
        rate = np.array([140.0 * 0.05 * np.cos(0.05 * i) / 1e-3, 0.0])
        if i == 200:  # an equal, not the same, state: the prediction is made again from it
            for s in steppers:
                s.set_state(s.get_state())
        for s in steppers:
            s.w_free  # the stepper's prediction for its next step, made when first read
        _same_prediction(steppers[0]._pred, steppers[1]._pred)
        for s in steppers:
            s.do_step(1e-3, s._x, speed, f, rate)
        _compare(fast, ref, steppers[1]._x, record)
        np.testing.assert_allclose(steppers[0].wire_height, steppers[1].wire_height, rtol=0,
                                   atol=MODAL_STEP_HEIGHT_ABS_M)
        if i == 100:
            saved = [s.get_state() for s in steppers]
        if i == 120:  # back to step 100, and on from there with other forces
            for s, state in zip(steppers, saved):
                s.set_state(state)
    _exercised(record)


def test_one_slot_steps_on_floats_as_on_arrays(statics):
    """A one-slot stepper's step and prediction on floats (CatenaryStepper._do_step_one) give
    the array path's numbers to the bit: the same IEEE operations, through slackening
    droppers, a force rate, a roll-back and a position off the line's end (clamped)."""
    steppers = []
    for floats in (True, False):
        dyn = ModalCatenaryDynamics.from_statics(statics, DynamicsOptions())
        s = CatenaryStepper(dyn, 1)
        s._one = floats
        s.initialize([40.0], [150.0], [83.3])
        steppers.append(s)
    saved = None
    for i in range(1, 261):
        f = np.array([150.0 + 140.0 * np.sin(0.05 * i)])
        rate = np.array([140.0 * 0.05 * np.cos(0.05 * i) / 1e-3])
        outs = []
        for s in steppers:
            w_free, G = s.prediction()
            outs.append((w_free.copy(), G.copy()))
            # once a step that ends off the line (its end clamped to the line's end)
            x = s._x if i != 130 else np.array([s._line_ends[1] - 0.01])
            s.do_step(1e-3, x, np.array([83.3]), f, rate)
            outs.append((s.wire_height.copy(), s.wire_velocity.copy(), s.support_uplift()))
        for a, b in zip(outs[:len(outs) // 2], outs[len(outs) // 2:]):
            for u, v in zip(a, b):
                np.testing.assert_array_equal(u, v)
        if i == 100:
            saved = [s.get_state() for s in steppers]
        if i == 120:
            for s, state in zip(steppers, saved):
                s.set_state(state)


@pytest.mark.skipif(not modal_kernels.INSTALLED, reason="numba is not installed (the fast extra)")
def test_one_loads_kernels_are_the_separate_kernels(statics):
    """predict_one and commit_one (one load's prediction and commit in one call each) give the
    numbers of the separate kernels they fuse (position, free_step, elongations, slack_step;
    slack_test, commit_step) to the bit, taut and with slack droppers."""
    dyn = ModalCatenaryDynamics.from_statics(statics, DynamicsOptions())
    dyn.use_kernels = True
    dt, x, f = 1e-3, np.array([40.0]), np.array([150.0])
    dyn.initialize(x, f)
    seen = set()
    for i in range(1, 201):
        x1, f1 = x + 83.3 * dt, _forces(i, 1)
        st, tab = dyn._state, dyn._tables[dt]
        pred = dyn.predict(dt, x1, f, x)
        one = pred._parts[2]
        # the separate kernels on the same inputs
        k, c = dyn._hermite(float(x1[0]))
        phi, sm, rs = modal_kernels.position(dyn._P_cw, dyn._el_cols, tab.small, dyn._Rs,
                                             np.array([k]), np.array([c]))
        np.testing.assert_array_equal(one.phi, phi)
        np.testing.assert_array_equal(one.rs, rs)
        X4 = dyn._stacked4(st)
        k0, c0 = dyn._hermite(float(x[0]))
        phi0 = modal_kernels.position(dyn._P_cw, dyn._el_cols, tab.small, dyn._Rs,
                                      np.array([k0]), np.array([c0]))[0]
        Xf, wv = np.empty((3, dyn.n_dofs)), np.empty((1, 2))
        modal_kernels.free_step(X4, tab.op.PX, tab.A4, f, phi0, tab.op.s_inv_af, 1, phi, Xf,
                                wv)
        np.testing.assert_array_equal(pred._parts[1], Xf)
        bt, bound = modal_kernels.elongations(dyn.BmT32, Xf[0], dyn._bt32_starts,
                                              dyn._bt32_bound)
        np.testing.assert_array_equal(pred._parts[8].bound, bound)
        slack = st.slack.any()
        seen.add(bool(slack))
        if slack:
            sl = dyn._slack_set(tab, st.slack)
            pos = dyn._one_position(tab, x1.tobytes(), np.ones(1, bool), c, phi, sm, rs)
            w_free, v_free, G, H, corr, btZa, Cm = modal_kernels.slack_step(
                sl.h0, sl.K1, sl.W, dyn.BmT, sl.idx, tab.cu, X4, Xf, sl.W1, pos.pz, pos.pzl,
                sl.bBtZs, bt, pos.btZa0, pos.phiZa0, pos.near, pos.Rl, pos.static, wv,
                tab.bdt2, tab.gdt)
            np.testing.assert_array_equal(pred._parts[9], corr)
            np.testing.assert_array_equal(pred._parts[7], btZa)
            np.testing.assert_array_equal(pred._parts[3][1], Cm)
            np.testing.assert_array_equal(pred.w_free, w_free)
            np.testing.assert_array_equal(pred.v_free, v_free)
        else:
            np.testing.assert_array_equal(pred.w_free, sm[:, 0] + wv[:, 0])
            np.testing.assert_array_equal(pred.v_free, wv[:, 1])
        # the commit: slack_test + commit_step on copies of what commit_one reads
        bt_free, btZa, elong, corr = (a.copy() if isinstance(a, np.ndarray) else a
                                      for a in pred._parts[6:10])
        exact, bt_el = elong.exact_rows().copy(), elong.bt.copy()
        expect = modal_kernels.slack_test(
            bt_free, btZa, f1, dyn.k_d, dyn.N0, elong.bound, dyn.BmT, elong.uf, bt_el, exact,
            dyn._no_corr if corr is None else corr)
        committed = expect.tobytes() == st.slack.tobytes()
        if committed:
            fix = pred._parts[3]
            Zs, Cm = ((dyn._no_zs, dyn._no_cm) if fix is None else
                      (np.ascontiguousarray(tab.op.Z[:, fix[0].idx]), fix[1]))
            X1, up = np.empty_like(X4), np.empty(dyn._sup_Phi.shape[0])
            modal_kernels.commit_step(X4.copy(), Xf, phi, tab.op.s_inv_1af, f1, Zs, Cm,
                                      tab.A4, X1, dyn._sup_Phi, rs, f1, up)
        assert dyn.commit(pred, f1) == committed
        np.testing.assert_array_equal(dyn._state.slack, expect)
        if committed:
            np.testing.assert_array_equal(dyn._state.u, X1[0])
            np.testing.assert_array_equal(dyn._state.a, X1[2])
            np.testing.assert_array_equal(dyn.support_uplift(), up)
            x, f = x1, f1
    assert seen == {False, True}


KERNEL_PROBE = r"""
import logging
import numpy as np
logging.basicConfig(level=logging.INFO, format="%(message)s")
from catenary_fmu import modal_kernels
step = modal_kernels.uplift
out = step(np.array([[1.0, 2.0], [0.0, 1.0]]), np.array([1.0, 1.0]), np.ones((2, 1)),
           np.array([0.5]))  # compiled (and cached) here
assert out.tolist() == [3.5, 1.5]
print(step.__module__, type(step).__name__)
"""


@pytest.mark.skipif(not modal_kernels.INSTALLED, reason="numba is not installed (the fast extra)")
def test_the_kernels_compile_nothing_while_stepping(statics):
    """A model's set-up warms every kernel (modal_numba.warm); steps with one load, two loads
    apart and two loads in one element then need no further compiled signature (a new one is
    compiled or loaded inside the stepping: a second each of two kernels once cost a
    two-pantograph run ~1.5 s there)."""
    fast, _ = _pair(statics, True)
    fast.initialize(np.array([40.0]), np.array([120.0]))
    count = {k: len(getattr(modal_kernels, k).signatures) for k in modal_kernels.KERNELS}
    for x0 in ((40.0,), (40.0, 80.0), (40.0, 40.4)):
        x = np.array(x0)
        f = _forces(0, x.size)
        fast.initialize(x, f)
        for i in range(1, 61):
            fast.step(1e-3, x, x + 83.3e-3, f, _forces(i, x.size))
            x, f = x + 83.3e-3, _forces(i, x.size)
    assert {k: len(getattr(modal_kernels, k).signatures) for k in modal_kernels.KERNELS} == count
    assert fast.use_kernels


@pytest.mark.skipif(not modal_kernels.INSTALLED, reason="numba is not installed (the fast extra)")
@pytest.mark.parametrize("cache", ["folder", "off", "not-a-folder"])
def test_compiled_kernels_load_from_the_machines_cache(tmp_path, cache):
    """The kernels are imported from a copy of modal_numba.py in the cache folder (so that
    numba's compiled cache beside it serves FMU instances unpacked elsewhere), named by the
    source's hash; with the cache off or unusable (a file where the folder should be), from
    the package itself. numba is imported only then, not with the catenary."""
    import hashlib
    import subprocess
    import sys
    from pathlib import Path

    root = {"folder": tmp_path / "cache", "off": "off",
            "not-a-folder": tmp_path / "file"}[cache]
    if cache == "not-a-folder":
        root.write_text("not a folder")
    env = dict(__import__("os").environ, OCL_COSIM_CACHE=str(root))
    done = subprocess.run([sys.executable, "-c", KERNEL_PROBE], capture_output=True, text=True,
                          env=env, timeout=300, cwd=Path(__file__).resolve().parents[1])
    assert done.returncode == 0, done.stderr
    module, kind = done.stdout.split()
    assert kind == "CPUDispatcher"
    source = Path(modal_kernels.__file__).with_name("modal_numba.py").read_bytes()
    tag = hashlib.sha256(source).hexdigest()[:16]
    if cache == "folder":
        assert module == f"ocl_modal_numba_{tag}"
        assert "compiling the modal step's kernels" in done.stderr  # said while it happens
        assert (root / "kernels" / f"ocl_modal_numba_{tag}.py").read_bytes() == source
        assert list((root / "kernels" / "__pycache__").glob("*.nbi"))  # numba's index
    else:
        assert module == "catenary_fmu.modal_numba"


@pytest.mark.parametrize("value, on", [(None, True), ("1", True), ("on", True), ("0", False),
                                       ("off", False), ("False", False), ("maybe", True)])
def test_the_kernels_are_used_unless_switched_off(monkeypatch, value, on):
    """With numba installed new models use the compiled kernels unless OCL_COSIM_NUMBA is 0
    (off, no, false, any case): they pay back their ~0.4 s of loading within one EN 50318 run
    through the FMUs (docs/fast_catenary.md, "Cost"); without numba the numpy step."""
    if value is None:
        monkeypatch.delenv(modal_kernels.SWITCH, raising=False)
    else:
        monkeypatch.setenv(modal_kernels.SWITCH, value)
    assert modal_kernels.enabled() is (on and modal_kernels.INSTALLED)


def test_the_catenary_does_not_import_numba():
    import subprocess
    import sys
    from pathlib import Path

    probe = ("import sys\nfrom catenary_fmu.core import create_catenary\n"
             "import catenary_fmu.modal, catenary_fmu.window\nprint('numba' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=300, cwd=Path(__file__).resolve().parents[1])
    assert done.stdout.strip() == "False", done.stderr


def _run_states(dyn, n=400, x0=(40.0, 80.0), speed=83.3):
    """(u, slack) after every step of test_step_gives_the_reference_numbers' two-load drive."""
    dt, x = 1e-3, np.array(x0)
    f = _forces(0, x.size)
    dyn.initialize(x, f)
    out = []
    for i in range(1, n + 1):
        x1, f1 = x + speed * dt, _forces(i, x.size)
        dyn.step(dt, x, x1, f, f1)
        out.append((dyn.get_state().u.copy(), dyn.slack.copy()))
        x, f = x1, f1
    return out


@pytest.mark.skipif(not modal_kernels.INSTALLED, reason="numba is not installed (the fast extra)")
def test_kernels_that_cannot_be_loaded_leave_the_numpy_step(statics, monkeypatch):
    """numba installed but its kernels not loadable (a broken llvmlite, say): a model that asked
    for them takes the numpy step, with the numpy step's numbers, and says so once."""
    def broken(which):
        raise ImportError("llvmlite is broken here")

    monkeypatch.setattr(modal_kernels, "_LOADED", {})
    monkeypatch.setattr(modal_kernels, "_load_kernels", broken)
    asked = ModalCatenaryDynamics.from_statics(statics)
    asked.use_kernels = True
    plain = ModalCatenaryDynamics.from_statics(statics)
    plain.use_kernels = False
    said = []

    class Said(logging.Handler):  # on the progress logger itself: it may not propagate
        def emit(self, record):
            said.append(record.getMessage())

    progress = logging.getLogger(PROGRESS_LOGGER)
    handler = Said(logging.WARNING)
    progress.addHandler(handler)
    try:
        got = _run_states(asked, n=60)
    finally:
        progress.removeHandler(handler)
    assert asked.use_kernels is False
    for (u, s), (u_ref, s_ref) in zip(got, _run_states(plain, n=60)):
        np.testing.assert_array_equal(u, u_ref)
        np.testing.assert_array_equal(s, s_ref)
    said = [m for m in said if "could not be loaded" in m]
    assert len(said) == 1 and "llvmlite is broken here" in said[0] and "numpy step" in said[0]


@pytest.mark.parametrize("kernels", KERNELS)
def test_the_float32_slack_test_decides_as_the_float64_product(statics, monkeypatch, kernels):
    """The droppers' free elongations come from a float32 copy of B^T (half the step's largest
    pass) with a bound on their rounding; a dropper whose force lies within it of zero is
    tested with its float64 row. Against the float64 product (bound 0), the run is bit for bit
    the same (the elongations enter only the decisions), and it stays so when every
    elongation is pushed by up to 0.9 of its bound, alternately up and down: the worst
    rounding the bound allows cannot change a decision."""
    from catenary_fmu import modal

    def exact(self, uf):
        return modal._FreeElongations(self.BmT @ uf, uf, np.zeros(self.k_d.size))

    def pushed(self, uf):
        el = original(self, uf)
        sign = np.where(np.arange(el.bt.size) % 2 == 0, 1.0, -1.0)
        el.bt += sign * 0.9 * el.bound / self.k_d  # elongation of 0.9 of the bound (N -> m)
        return el

    original = modal.ModalCatenaryDynamics._free_elongations
    runs = {}
    for name, method in (("float32", original), ("float64", exact), ("pushed", pushed)):
        monkeypatch.setattr(modal.ModalCatenaryDynamics, "_free_elongations", method)
        fast = ModalCatenaryDynamics.from_statics(statics)
        fast.use_kernels = kernels
        runs[name] = _run_states(fast)
    ref = runs["float64"]
    assert sum(int(s.sum()) for _, s in ref) > 100  # droppers went slack and taut again
    for name in ("float32", "pushed"):
        for (u, s), (u_ref, s_ref) in zip(runs[name], ref):
            np.testing.assert_array_equal(s, s_ref)
            np.testing.assert_array_equal(u, u_ref)
    # and the push does reach droppers near zero (the guard is what keeps the decisions)
    made = []

    def spy(self, uf):
        made.append(pushed(self, uf))
        return made[-1]

    monkeypatch.setattr(modal.ModalCatenaryDynamics, "_free_elongations", spy)
    fast = ModalCatenaryDynamics.from_statics(statics)
    fast.use_kernels = kernels
    _run_states(fast)
    made = sum(int(el.exact.sum()) for el in made if el.exact is not None)
    assert made > 0  # rows were tested in float64 because the float32 value was too near zero
