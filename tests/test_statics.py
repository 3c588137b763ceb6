"""Statics: analytic references (cable sag, beams), form-finding of the presets (seed Eq. 5-8)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from catenary_fmu.catenary import MeshOptions
from catenary_fmu.formfinding import FormFindingProblem, solve_form_finding
from catenary_fmu.line import load_line
from catenary_fmu.statics import form_find, solve_equilibrium, uniformity
from catenary_fmu.structure import DropperSet, Springs, Structure, Wire
from catenary_fmu.structure import GRAVITY
from tolerances import (BEAM_THEORY_REL, BENCHMARK_DROPPER_ABS_M, DIM_AGREEMENT_M,
                        ELASTIC_CATENARY_REL, HEIGHT_ABS_M, MOVED_WEIGHT_REL, PARABOLIC_SAG_REL,
                        RESOLVE_ABS_M, SAG_BETWEEN_DROPPERS_OF_STRING,
                        STRAIGHT_CONTACT_WIRE_ABS_M, TENSION_REL, TENSIONED_BEAM_REL)

SEED_PRESETS = ["seed-low", "seed-base", "seed-high"]


def single_wire(n_el, span, EA, EI, mass, fixed_dofs, applied_x=0.0):
    """One wire along x in the vertical plane, nodes 0..n_el."""
    n = n_el + 1
    no = np.zeros(0, int)
    applied = np.zeros(4 * n)
    applied[4 * (n - 1)] = applied_x
    s = Structure(dim=2, n_nodes=n, wires=(Wire("w", np.arange(n), EA, EI, mass),),
                  droppers=DropperSet(no, no, None, 1.0, 0.0, 0.0, 0.0),
                  springs=Springs(no, np.zeros(0), np.zeros(0)), mass_nodes=no,
                  masses=np.zeros(0), fixed_dofs=np.asarray(fixed_dofs, int), applied=applied)
    x = np.linspace(0.0, span, n)
    return s, x


def straight(s, x, stretch):
    q = np.zeros(s.n_dofs)
    q[0::4] = x
    q[2::4] = stretch
    L0 = np.diff(x) / stretch
    return q, L0


def form_find_cable(H, span, w_mass, EA, n_el=50):
    """Form-finding of a cable without EI: x prescribed, the ends held, tension H at the right."""
    n = n_el + 1
    s, x = single_wire(n_el, span, EA, 0.0, w_mass, [], applied_x=H)
    q, L0 = straight(s, x, 1.0 + H / EA)
    ends_z = [1, 4 * (n - 1) + 1]
    problem = FormFindingProblem(structure=s, q0=q, L0=L0,
                                 prescribed=np.concatenate([np.arange(n) * 4, ends_z]),
                                 force_dofs=np.array([0] + ends_z))
    return s, x, solve_form_finding(problem)


def irvine_sag(H, span, w, EA):
    """Mid-span sag of Irvine's elastic catenary (level supports, weight w per unstrained length)."""
    def span_of(S0):
        return H * S0 / EA + 2 * H / w * math.asinh(w * S0 / (2 * H)) - span
    S0 = brentq(span_of, 0.5 * span, 1.5 * span)
    return H / w * (math.sqrt(1 + (w * S0 / (2 * H)) ** 2) - 1) + w * S0**2 / (8 * EA)


def test_cable_under_own_weight_has_the_parabolic_and_the_exact_elastic_catenary_sag():
    H, span, mass, EA = 20000.0, 50.0, 1.068, 1.44e7
    s, x, sol = form_find_cable(H, span, mass, EA)
    z = sol.q[1::4]
    sag = -z[len(z) // 2]
    w = mass * s.gravity
    assert sag == pytest.approx(w * span**2 / (8 * H), rel=PARABOLIC_SAG_REL)
    assert sag == pytest.approx(irvine_sag(H, span, w, EA), rel=ELASTIC_CATENARY_REL)
    # the tension the ends see is the prescribed one
    assert -sol.support_forces[0] == pytest.approx(H, rel=1e-12)
    # each end carries half the weight
    assert sol.support_forces[1] == pytest.approx(0.5 * w * sol.L0.sum(), rel=1e-9)


def test_simply_supported_beam_deflects_as_beam_theory():
    """Euler-Bernoulli: delta = P L^3 / (48 EI) under a mid-span point load (no tension)."""
    L, EI, EA, P = 2.0, 195.0, 1.8e7, 0.01
    n_el = 8
    n = n_el + 1
    # pinned at the left (x, z), roller at the right (z): no membrane action
    s, x = single_wire(n_el, L, EA, EI, 0.0, [0, 1, 4 * (n - 1) + 1])
    q, L0 = straight(s, x, 1.0)
    load = np.zeros(s.n_dofs)
    load[4 * (n // 2) + 1] = -P
    q1, _, _ = solve_equilibrium(s, q, L0, extra_force=load)
    delta = -q1[4 * (n // 2) + 1]
    assert delta == pytest.approx(P * L**3 / (48 * EI), rel=BEAM_THEORY_REL)


def test_tensioned_beam_deflects_as_the_tensioned_beam_solution():
    """A wire with EI and tension T under a mid-span point load P:
    delta = P / (2 T) (L/2 - tanh(lambda L / 2) / lambda), lambda = sqrt(T / EI)."""
    L, EI, EA, T, P = 2.0, 195.0, 1.8e7, 20000.0, 1.0
    n_el = 64
    n = n_el + 1
    s, x = single_wire(n_el, L, EA, EI, 0.0, [0, 1, 4 * (n - 1) + 1], applied_x=T)
    q, L0 = straight(s, x, 1.0 + T / EA)
    L0 = np.diff(x) / (1.0 + T / EA)
    q0, _, _ = solve_equilibrium(s, q, L0)
    load = np.zeros(s.n_dofs)
    load[4 * (n // 2) + 1] = -P
    q1, _, _ = solve_equilibrium(s, q0, L0, extra_force=load)
    delta = -(q1 - q0)[4 * (n // 2) + 1]
    lam = math.sqrt(T / EI)
    expected = P / (2 * T) * (L / 2 - math.tanh(lam * L / 2) / lam)
    assert delta == pytest.approx(expected, rel=TENSIONED_BEAM_REL)


def test_assembled_tangents_equal_finite_differences_of_the_residual():
    """K_C, K_L and dW/dL0 of a whole catenary (wires, droppers, springs) against central
    differences of F(q, L0) - W(L0)."""
    line = load_line("benchmark-2018-type")
    st = form_find(line, MeshOptions(element_length_m=5.0, dim=3))
    s = st.structure
    rng = np.random.default_rng(0)
    q = st.q + rng.normal(scale=1e-3, size=st.q.size)
    L0 = st.L0 * (1 + rng.normal(scale=1e-4, size=st.L0.size))

    def R(qq, LL):
        return s.assemble(qq, LL, tangent=False).F - s.weight(LL)[0]

    asm = s.assemble(q, L0)
    _, dW = s.weight(L0)
    KL = (asm.KL - dW).toarray()
    K = asm.K.toarray()
    h = 1e-6
    for j in rng.choice(s.n_dofs, 25, replace=False):
        dq = np.zeros_like(q)
        dq[j] = h
        fd = (R(q + dq, L0) - R(q - dq, L0)) / (2 * h)
        assert np.abs(fd - K[:, j]).max() < 1e-5 * np.abs(K).max()
    for j in rng.choice(s.n_lengths, 25, replace=False):
        dL = np.zeros_like(L0)
        dL[j] = h
        fd = (R(q, L0 + dL) - R(q, L0 - dL)) / (2 * h)
        assert np.abs(fd - KL[:, j]).max() < 1e-5 * np.abs(KL).max()


@pytest.fixture(scope="module")
def found():
    """Form-finding of every preset once (2D, 0.5 m elements: the dynamic model's mesh)."""
    names = SEED_PRESETS + ["en50318-2002", "benchmark-2018-type"]
    return {n: form_find(load_line(n), MeshOptions(element_length_m=0.5, dim=2)) for n in names}


@pytest.mark.parametrize("name", SEED_PRESETS + ["en50318-2002", "benchmark-2018-type"])
def test_form_finding_meets_heights_and_tensions_and_resolves_to_the_same_geometry(found, name):
    st = found[name]
    check = st.verify()  # equilibrium again from the found unstrained lengths alone
    assert check.max_height_error_m < HEIGHT_ABS_M
    assert check.max_coordinate_change_m < RESOLVE_ABS_M
    for wire in ("contact_wire", "messenger_wire"):
        t = st.tensions()[wire]
        assert abs(t["horizontal_min_N"] / t["design_N"] - 1) < TENSION_REL
        assert abs(t["horizontal_max_N"] / t["design_N"] - 1) < TENSION_REL
    assert st.tensions()["droppers"]["min_N"] > 0.0


@pytest.mark.parametrize("per_mille", [0.0, 0.2, 0.5, 1.0])
def test_presag_targets_are_met_for_the_study_range(per_mille):
    line = load_line("seed-base").with_presag(per_mille)
    st = form_find(line, MeshOptions(element_length_m=1.0, dim=2))
    assert st.verify().max_height_error_m < HEIGHT_ABS_M
    mid = st.target_heights()[7][2]
    assert mid == pytest.approx(-per_mille * 1e-3 * 50.0 * (1 - 0.0), abs=1e-12)


def test_presag_lengthens_the_middle_dropper_as_string_theory_says():
    """A pre-sag s (parabola through the supports) curves the contact wire so that its tension
    carries 8 T_CW s / L^2 per metre of its weight itself; the droppers hand that much less to the
    messenger, which rises at mid-span by that load's moment over T_MW. The mid dropper grows by
    s (1 + T_CW / T_MW). 2 %: the loads go through 5 discrete droppers, not continuously."""
    a = form_find(load_line("seed-base").with_presag(0.0), MeshOptions(1.0, 2))
    b = form_find(load_line("seed-base").with_presag(1.0), MeshOptions(1.0, 2))
    grow = b.dropper_lengths()[7][2] - a.dropper_lengths()[7][2]
    assert grow == pytest.approx(0.050 * (1 + 27000.0 / 20000.0), rel=0.02)


def test_benchmark_dropper_lengths_are_within_1_cm_of_the_nominal_ones(found):
    nominal = [1.017, 0.896, 0.810, 0.758, 0.741, 0.758, 0.810, 0.896, 1.017]
    st = found["benchmark-2018-type"]
    for span in st.dropper_lengths()[1:-1]:  # inner spans; the end spans feel the anchors
        assert np.abs(np.asarray(span) - nominal).max() < BENCHMARK_DROPPER_ABS_M


def test_two_and_three_dimensional_models_agree_in_the_vertical_plane():
    line = load_line("seed-base")
    a = form_find(line, MeshOptions(element_length_m=1.0, dim=2))
    b = form_find(line, MeshOptions(element_length_m=1.0, dim=3))
    da = np.concatenate([np.asarray(s) for s in a.dropper_lengths()])
    db = np.concatenate([np.asarray(s) for s in b.dropper_lengths()])
    assert np.abs(da - db).max() < DIM_AGREEMENT_M
    xa, ea = a.elasticity_profile(points_per_span=21)
    xb, eb = b.elasticity_profile(points_per_span=21)
    np.testing.assert_allclose(ea, eb, rtol=1e-3)
    # in 3D the registration carries the stagger's lateral pull, 2 T sin(alpha) at inner supports;
    # the wire's EI rounds the kink over ~sqrt(EI/T) = 7 cm (resolved only to the element length),
    # which steepens the straight part of the span slightly: 1 %
    f = dict(zip(b.support_force_dofs.tolist(), b.support_forces.tolist()))
    m = b.model
    lateral = [abs(f[int(d)]) for d in m.dof(0, m.support_index[1:-1], 1)]
    alpha = math.atan(2 * 0.3 / 50.0)
    assert np.allclose(lateral, 2 * 27000.0 * math.sin(alpha), rtol=1e-2)


def test_elasticity_is_the_small_force_static_uplift(found):
    """Tangent elasticity against a nonlinear static solve with a 1 N uplift."""
    st = found["seed-base"]
    x = np.array([377.3])
    e = st.elasticity(x)[0]
    load = st.point_load_vectors(x).toarray()[:, 0]
    q, _, _ = solve_equilibrium(st.structure, st.q, st.L0, extra_force=load)
    assert load @ (q - st.q) == pytest.approx(e, rel=1e-4)


def test_elasticity_falls_with_the_total_tension(found):
    """Far from the supports the catenary acts as one string of tension T_CW + T_MW, so the
    mid-span elasticity scales as 1 / (T_CW + T_MW) (Kiessling et al.); the droppers' and
    supports' own flexibility makes the scaling approximate (3 %)."""
    e = {}
    for name in SEED_PRESETS:
        st = found[name]
        x0 = st.line.support_x_m[7]
        e[name] = st.elasticity(np.array([x0 + 25.0]))[0]
        line = st.line
        e[name] *= line.contact_wire.tension_N + line.messenger_wire.tension_N
    assert e["seed-low"] == pytest.approx(e["seed-high"], rel=0.03)
    assert e["seed-base"] == pytest.approx(e["seed-high"], rel=0.03)


def test_elasticity_is_higher_at_mid_span_than_at_the_supports(found):
    for name in SEED_PRESETS:
        x, e = found[name].elasticity_profile(points_per_span=51)
        assert e[25] > 1.3 * e[0]
        assert 0.1 < uniformity(e) < 0.6


def _between_droppers(name: str, shape: str):
    """Form-found line (0.25 m elements): per inner dropper interval (d, sag below the chord at
    its middle, largest |height - chord| in it), the heights at the droppers minus their
    targets, and the total weight."""
    line = load_line(name).with_contact_wire_shape(shape)
    st = form_find(line, MeshOptions(element_length_m=0.25, dim=2))
    m, z = st.model, st.contact_wire_profile()
    held = np.unique(np.concatenate([m.support_index, m.dropper_index]))
    chord = np.interp(m.x, m.x[held], z[held])
    intervals = []
    for a, b in zip(held[:-1], held[1:]):
        if line.support_x_m[1] <= m.x[a] and m.x[b] <= line.support_x_m[-2] and (b - a) % 2 == 0:
            mid = (a + b) // 2
            intervals.append((m.x[b] - m.x[a], chord[mid] - z[mid],
                              np.abs(z[a:b + 1] - chord[a:b + 1]).max()))
    targets = np.concatenate(st.target_heights()) + line.contact_wire_height_m
    W, _ = st.structure.weight(st.L0)
    return line, intervals, z[m.dropper_index] - targets, W.sum()


@pytest.mark.parametrize("name", ["seed-base", "en50318-2002"])
def test_the_contact_wire_sags_between_droppers_unless_straightened(name):
    """As form-found the contact wire sags between droppers as a tensioned wire under its own
    weight does (a little less than the string's w d^2 / 8T: its bending stiffness); with
    contact_wire_shape = "straight" it is straight between droppers (its weight carried there),
    the droppers still at their design heights and the weight the same."""
    line, sagging, at_droppers, weight = _between_droppers(name, "sagging")
    cw = line.contact_wire
    w = cw.mass_kg_per_m * GRAVITY
    assert sagging and np.abs(at_droppers).max() < HEIGHT_ABS_M
    for d, sag, _ in sagging:
        low, high = SAG_BETWEEN_DROPPERS_OF_STRING
        assert low <= sag / (w * d * d / (8 * cw.tension_N)) <= high, (d, sag)
    assert max(s for _, s, _ in sagging) > 3e-3  # a few mm
    _, straight, at_droppers, moved = _between_droppers(name, "straight")
    assert np.abs(at_droppers).max() < HEIGHT_ABS_M
    assert max(dev for _, _, dev in straight) < STRAIGHT_CONTACT_WIRE_ABS_M
    assert moved == pytest.approx(weight, rel=MOVED_WEIGHT_REL)
