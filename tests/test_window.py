"""The moving-window catenary (catenary_fmu/window.py, `model = "window"`): the full mesh around
the loads, an element per dropper interval elsewhere, the window following the loads.

Exactness checks (the interpolation, a window over the whole line = the full model, state round
trips across a move) and every EN 50367 statistic against the full model on short runs of a
6-span line with a small window (so that it moves); the long cases' table is
docs/scripts/fast_catenary_accuracy.py --model window -> docs/fast_catenary.md. No timing here
(benchmarks/fast_catenary.py)."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest

from catenary_fmu.core import CatenaryConfigError, CatenaryStepper, create_catenary
from catenary_fmu.dynamics import CatenaryState
from catenary_fmu.window import key_nodes, window_basis
from drive import direct_and_in_process, direct_run, drive_moving_force
from orchestrator.analysis.evaluation import evaluate

from tolerances import (WINDOW_INTERPOLATION_ABS, WINDOW_WHOLE_LINE_ABS_M,
                        assert_within_fast_acceptance)

SMALL = {"window_behind_m": 60.0, "window_ahead_m": 60.0,
         "window_mid_m": 60.0}  # moves every span of 6, with every zone


@pytest.fixture(scope="module")
def six_spans(tmp_path_factory):
    path = tmp_path_factory.mktemp("lines") / "en50318-6-spans.toml"
    path.write_text('[line]\nextends = "en50318-2002"\nname = "short-6"\n[spans]\ncount = 6\n')
    return str(path)


def _drive(dyn, n=600, x0=100.0):
    return drive_moving_force(dyn, n, x0)


def test_interpolation_is_exact_for_cubic_fields(six_spans):
    """Inside each coarse element the wire's nodes follow the cubic Hermite interpolation of the
    kept nodes in the unstressed arc length: a displacement field that is one cubic in that
    length along the contact wire (positions and slopes) comes back exactly at every node."""
    dyn = create_catenary({"line": six_spans, "element_length_m": 1.0, "model": "window"})
    setup, fine = dyn.setup, dyn.fine
    s = setup.structure
    n, d = s.ndpn, s.dim
    fine_node = np.zeros(s.n_nodes, bool)
    fine_node[(dyn._node_x > 150.0) & (dyn._node_x < 210.0)] = True
    basis = window_basis(setup, fine, fine_node)
    assert basis.dofs.size < fine.free.size / 2  # the coarse part is coarse
    wire = s.wires[setup.load_wire]
    nodes = np.asarray(wire.nodes)
    arc = np.concatenate([[0.0], np.cumsum(setup.L0[s.length_slices()[wire.name]])])
    arc = arc / arc[-1]
    field = np.zeros(s.n_dofs)
    for c, (p, dp) in enumerate(((lambda t: 0.3 - t + 2 * t**2 - t**3,
                                  lambda t: -1 + 4 * t - 3 * t**2),
                                 (lambda t: 0.1 + 0.5 * t**3, lambda t: 1.5 * t**2))):
        field[nodes * n + c] = p(arc)
        field[nodes * n + d + c] = dp(arc) / setup.L0[s.length_slices()[wire.name]].sum()
    got = basis.T @ field[basis.dofs]
    sx = dyn._sx
    x = dyn._node_x[nodes]
    inner = nodes[(x >= sx[1]) & (x <= sx[-2])]  # away from the anchors (fixed DOFs)
    check = fine.red[(inner[:, None] * n + np.arange(n)).ravel()]
    np.testing.assert_allclose(got[check], field[fine.free][check], atol=WINDOW_INTERPOLATION_ABS)
    kept, _ = key_nodes(setup)
    assert set(np.asarray(s.droppers.bottom)) <= set(np.unique(basis.dofs // n))  # kept
    assert set(kept) <= set(np.unique(basis.dofs // n)) | set(np.asarray(s.fixed_dofs) // n)


def test_a_window_over_the_whole_line_is_the_full_model(six_spans):
    cfg = {"line": six_spans, "element_length_m": 1.0}
    full = create_catenary(cfg)
    whole = create_catenary({**cfg, "model": "window", "window_behind_m": 1e4,
                             "window_ahead_m": 1e4})
    a, b = _drive(full), _drive(whole)
    assert a[:, -1].max() > 0  # droppers went slack
    np.testing.assert_allclose(b, a, atol=WINDOW_WHOLE_LINE_ABS_M)


def test_the_window_follows_the_load(six_spans):
    dyn = create_catenary({"line": six_spans, "element_length_m": 1.0, "model": "window",
                           **SMALL})
    out = _drive(dyn, n=1500, x0=70.0)  # 70 -> 190 m: two supports crossed
    assert dyn.moves >= 2 and np.isfinite(out).all()
    assert dyn._fine_at([190.0 - 50.0, 190.0, 190.0 + 50.0]).all()
    assert not dyn._fine_at([10.0, 350.0]).any()  # far behind and far ahead: coarse


def _direct(extra, offsets=(0.0,), start=50.0, end=440.0):
    ts = direct_run({"line": "en50318-2002", "element_length_m": 1.0, **extra},
                    [{"preset": "en50318-2002", "offset_m": o} for o in offsets],
                    speed_m_s=300 / 3.6, start_m=start, end_m=end, time_step_s=1e-3)
    return ts, evaluate(ts, (3, 6), 20.0, 300 / 3.6)


@pytest.mark.parametrize("offsets", [(0.0,), (0.0, 40.0)], ids=["one", "two-pantographs"])
def test_every_statistic_within_the_acceptance(offsets):
    """The EN 50318 line (10 spans) with the default window (120 m behind, 240 m ahead: it
    moves four times and leaves two to four spans coarse behind and ahead)."""
    _, full = _direct({}, offsets)
    _, fast = _direct({"model": "window"}, offsets)
    assert_within_fast_acceptance(full, fast)


def test_heights_outside_the_window_are_read_through_the_interpolation(six_spans):
    """An unused slot (no force) may sit anywhere: its height is the interpolated one, and with
    the window over the whole line the same as read inside."""
    cfg = {"line": six_spans, "element_length_m": 1.0, "model": "window", **SMALL}
    dyn = create_catenary(cfg)
    _drive(dyn, n=200, x0=100.0)
    far = np.array([200.5, 250.0, 333.3])
    assert not dyn._fine_at(far).any()
    st = dyn._inner._require()
    u = dyn._inner.basis.T @ st.u  # the fine displacement field
    full = create_catenary({"line": six_spans, "element_length_m": 1.0})
    e, coef = full._locate(far)
    idx = full._cw_red[e]
    want = np.einsum("pa,pa->p", coef, np.where(idx >= 0, u[np.maximum(idx, 0)], 0.0)
                     + dyn.setup.q[full._cw_full[e]])
    np.testing.assert_allclose(dyn.wire_height(far), want, atol=1e-12)


def test_state_round_trip_across_a_move_and_the_fmu_serialisation(six_spans):
    stepper = CatenaryStepper(create_catenary({"line": six_spans, "element_length_m": 1.0,
                                               "model": "window", **SMALL}), 2)
    stepper.initialize([100.0, 10.0], [120.0, 0.0], [80.0, 80.0])
    for _ in range(50):
        stepper.do_step(1e-3, stepper._x, [80.0, 80.0], [125.0, 0.0], [0.0, 0.0])
    saved = stepper.get_state()
    window = tuple(saved[0].window)
    h, up = stepper.wire_height.copy(), stepper.support_uplift().copy()
    runs = []
    for _ in range(2):
        for _ in range(400):  # 32 m: the window moves
            stepper.do_step(1e-3, stepper._x, [80.0, 80.0], [140.0, 0.0], [0.0, 0.0])
        runs.append((stepper.wire_height.copy(), tuple(stepper.get_state()[0].window)))
        assert runs[-1][1] != window
        # back through the FMU slave's npz flattening of the state's fields
        dyn, *arrays = saved
        buffer = io.BytesIO()
        np.savez(buffer, **{f.name: np.asarray(getattr(dyn, f.name))
                            for f in dataclasses.fields(dyn)})
        with np.load(io.BytesIO(buffer.getvalue()), allow_pickle=False) as z:
            back = CatenaryState(**{k: (z[k].item() if z[k].ndim == 0 else z[k].copy())
                                    for k in z.files})
        stepper.set_state((back, *arrays))
        np.testing.assert_array_equal(stepper.wire_height, h)
        np.testing.assert_array_equal(stepper.support_uplift(), up)
    np.testing.assert_array_equal(runs[0][0], runs[1][0])


def test_window_settings_are_checked():
    with pytest.raises(CatenaryConfigError, match="window_ahead_m"):
        create_catenary({"model": "window", "window_ahead_m": -1.0})


def test_a_state_of_another_model_is_refused(six_spans):
    dyn = create_catenary({"line": six_spans, "element_length_m": 1.0, "model": "window"})
    dyn.initialize([100.0], [120.0])
    with pytest.raises(ValueError, match="window"):
        dyn.set_state(CatenaryState(time=0.0, u=np.zeros(3), v=np.zeros(3), a=np.zeros(3),
                                    slack=np.zeros(0, bool)))


# The implicit master's trial steps converge to its own tolerance (the full model: 1.5e-5 N from
# the direct driver on this case); predicted-implicit takes the catenary's step exactly (1e-10 N).
DRIVERS_AGREE_N = {"predicted-implicit": 1e-6, "implicit": 1e-4}


@pytest.mark.parametrize("algorithm", ["predicted-implicit", "implicit"])
def test_the_scenario_selects_the_window_for_every_driver(six_spans, tmp_path, algorithm):
    """`run.catenary_model = "window"` reaches the core in the direct driver and the FMU's
    `model` parameter in the in-process driver (the FMU's own slave code): the same forces, also
    under the implicit master, whose trial steps restore the FMU's state across the window's
    moves."""
    path = tmp_path / "window.toml"
    path.write_text(f'[line]\nfile = "{six_spans}"\n[[pantograph]]\npreset = "en50318-2002"\n'
                    '[run]\nspeed_km_h = 300.0\nstart_m = 30.0\nend_m = 330.0\n'
                    f'catenary_model = "window"\nalgorithm = "{algorithm}"\n'
                    '[evaluation]\nspans = [3, 4]\n')
    _, direct, in_process = direct_and_in_process(path)
    assert direct.ts.info["catenary"]["config"]["model"] == "window"
    assert in_process.record["fmu_parameters"]["catenary"]["model"] == "window"
    assert direct.ts.info["catenary"]["window"]["moves"] >= 3
    np.testing.assert_allclose(in_process.ts.contact_force_N, direct.ts.contact_force_N,
                               atol=DRIVERS_AGREE_N[algorithm])
