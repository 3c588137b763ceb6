"""Lumped pantograph: analytic references first, then integrator properties, then input errors."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from pantograph_fmu import (
    LumpedPantograph,
    PantographParameterError,
    PantographState,
    list_presets,
    load_params,
    load_preset,
    system_matrices,
)
from tolerances import PANTOGRAPH_STEP_REL

# Tolerances, each with its reason.
# Eigenvalues of a 2x2 problem by two routes (closed form, LAPACK): round-off only.
EIGEN_RTOL = 1e-10
# Trapezoidal rule lengthens a period by (omega h)^2 / 12: < 1e-5 at h = 1e-4 s, omega < 100 rad/s;
# zero crossings located by linear interpolation add ~1e-6.
PERIOD_RTOL = 1e-4
# Average acceleration conserves a linear undamped system's energy exactly: only round-off drifts.
ENERGY_RTOL = 1e-9
# Static solves of 2x2 / 3x3 systems: round-off.
STATIC_RTOL = 1e-12
# (K^-1)_00 of the free chain by LAPACK: round-off times cond(K), ~1e6 with dsa380's 0.1 N/m roof.
CONDITIONED_RTOL = 1e-9
# dsa380's roof spring (0.1 N/m) would take k_roof / (k_up + k_roof) ~ 2e-5 of the uplift off the
# wire if it were unstrained with the head touching the wire; with the roof preload (model.py,
# "Static uplift convention") the force is exact, so this bound holds with a wide margin.
SOFT_ROOF_RTOL = 1e-4
# After the transient dies out the contact force settles to the statics (decay < e^-9 here).
SETTLED_RTOL = 1e-6

WIRE_HEIGHT_M = 5.3
KM_H = 1.0 / 3.6
REFERENCE_DIR = Path(__file__).resolve().parents[2] / "shared" / "reference"


def undamped(name: str):
    params = load_preset(name)
    return params.replace(damping_Ns_per_m=(0.0,) * params.n_masses)


def contact_matrices(params):
    mass, damping, stiffness = system_matrices(params)
    stiffness = stiffness.copy()
    stiffness[0, 0] += params.contact_stiffness_N_per_m     # seed Eq. (11), in contact
    return mass, damping, stiffness


def series(*springs: float) -> float:
    return 0.0 if min(springs) == 0.0 else 1.0 / sum(1.0 / k for k in springs)


def loads(params, speed_m_per_s: float) -> np.ndarray:
    """F0 on the lowest mass plus the aerodynamic force on its mass (pantographs.toml)."""
    out = np.zeros(params.n_masses)
    out[-1] += params.static_force_N
    if params.aero_mass_index is not None:
        out[params.aero_mass_index] += params.aerodynamic_force(speed_m_per_s)
    return out


def uplift(params, speed_m_per_s: float) -> float:
    """F0 + F_aero: the static contact force at the working height (EN 50206-1, recalled)."""
    return params.static_force_N + params.aerodynamic_force(speed_m_per_s)


def expected_static_force(params, speed_m_per_s: float) -> float:
    """Contact force by hand with every spring unstrained at the reference (no roof preload): a
    load on mass j splits between the springs above and below it. Linear in the loads, so a
    difference of two values is the response to a change of load about any equilibrium."""
    k = params.stiffness_N_per_m
    total = 0.0
    for j, load in enumerate(loads(params, speed_m_per_s)):
        up = series(params.contact_stiffness_N_per_m, *k[:j])
        down = series(*k[j:])
        total += load * up / (up + down)
    return total


def roof_preload(params, speed_m_per_s: float) -> float:
    """P = k_roof z_low by hand (model.py, "Static uplift convention"): without its roof spring
    the chain carries the whole uplift through the contact spring, and each spring above mass i + 1
    the loads below it, so z_low = uplift / k_s + sum_i (loads below spring i) / k_i."""
    load = loads(params, speed_m_per_s)
    k = params.stiffness_N_per_m
    z_low = uplift(params, speed_m_per_s) / params.contact_stiffness_N_per_m
    for i in range(params.n_masses - 1):
        z_low += load[i + 1:].sum() / k[i]
    return k[-1] * z_low


def wire_stiffness(params) -> float:
    """k_eff = d(contact force)/d(wire height) in statics, from the matrices: the contact spring
    in series with the chain to the roof, whose compliance at the head is (K^-1)_00."""
    _, _, stiffness = system_matrices(params)
    return 1.0 / (1.0 / params.contact_stiffness_N_per_m + np.linalg.inv(stiffness)[0, 0])


def zero_crossing_period(t: np.ndarray, q: np.ndarray) -> float:
    s = np.flatnonzero(np.sign(q[:-1]) * np.sign(q[1:]) < 0)
    crossings = t[s] - q[s] * (t[s + 1] - t[s]) / (q[s + 1] - q[s])
    return 2.0 * float(np.mean(np.diff(crossings)))


# -- (a) frequencies ---------------------------------------------------------------------------

def test_eigenfrequencies_match_two_mass_closed_form():
    p = undamped("en50318-2002")
    (m1, m2), (k1, k2), ks = p.masses_kg, p.stiffness_N_per_m, p.contact_stiffness_N_per_m
    # det(K - w^2 M) = 0 for the chain wire-ks-m1-k1-m2-k2-roof
    a, b, c = m1 * m2, -(m1 * (k1 + k2) + m2 * (k1 + ks)), (k1 + ks) * (k1 + k2) - k1**2
    closed = np.sort(np.roots([a, b, c]).real)
    mass, _, stiffness = contact_matrices(p)
    omega2 = scipy.linalg.eigh(stiffness, mass, eigvals_only=True)
    np.testing.assert_allclose(omega2, closed, rtol=EIGEN_RTOL)


@pytest.mark.parametrize("mode", [0, 1])
def test_free_oscillation_period_matches_eigenfrequency(mode):
    p = undamped("en50318-2002")
    mass, _, stiffness = contact_matrices(p)
    omega2, shapes = scipy.linalg.eigh(stiffness, mass)
    omega = math.sqrt(omega2[mode])
    model = LumpedPantograph(p, max_substep=1e-4)
    model.initialize(WIRE_HEIGHT_M)
    # Raise the wire by 0.2 mm (the head stays in contact) and hold it: free vibration about the
    # new equilibrium u*; the modal coordinate phi^T M (u - u*) oscillates at exactly omega.
    # u* carries the roof preload P with F0 (model.py, "Static uplift convention").
    lift = 2e-4
    forces = np.zeros(p.n_masses)
    forces[-1] = p.static_force_N + roof_preload(p, 0.0)
    forces[0] += p.contact_stiffness_N_per_m * lift
    u_eq = np.linalg.solve(stiffness, forces)
    t, q = [], []
    for _ in range(int(round(4.0 * 2 * math.pi / omega / 1e-4)) + 1):   # four periods
        model.step(1e-4, WIRE_HEIGHT_M + lift, 0.0, 0.0)
        assert model.contact_force > 0.0
        t.append(model.time)
        q.append(shapes[:, mode] @ mass @ (model.displacements - u_eq))
    period = zero_crossing_period(np.array(t), np.array(q))
    assert period == pytest.approx(2 * math.pi / omega, rel=PERIOD_RTOL)


# -- (b) energy --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["en50318-2002", "dsa380"])
def test_undamped_energy_conserved_over_many_periods(name):
    p = undamped(name)
    mass, _, stiffness = contact_matrices(p)
    model = LumpedPantograph(p, max_substep=1e-4)
    model.initialize(WIRE_HEIGHT_M)
    lift = 2e-4
    forces = loads(p, 0.0)
    forces[-1] += roof_preload(p, 0.0)          # the constant roof preload (as F0 does)
    forces[0] += p.contact_stiffness_N_per_m * lift
    u_eq = np.linalg.solve(stiffness, forces)

    def energy() -> float:
        v, du = model.velocities, model.displacements - u_eq
        return 0.5 * v @ mass @ v + 0.5 * du @ stiffness @ du

    model.step(1e-3, WIRE_HEIGHT_M + lift, 0.0, 0.0)   # the jump itself is not autonomous
    start = energy()
    slowest_period = 2 * math.pi / math.sqrt(scipy.linalg.eigh(stiffness, mass)[0][0])
    energies = []
    for _ in range(int(20 * slowest_period / 1e-3)):   # >= 20 slowest periods, many more fast
        model.step(1e-3, WIRE_HEIGHT_M + lift, 0.0, 0.0)
        energies.append(energy())
    assert start > 0.0
    np.testing.assert_allclose(energies, start, rtol=ENERGY_RTOL)


# -- (c) statics -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["en50318-2002", "dsa380", "benchmark-3mass"])
@pytest.mark.parametrize("speed_km_h", [0.0, 300.0])
def test_initial_contact_force_is_the_exact_static_value(name, speed_km_h):
    p = load_preset(name)
    model = LumpedPantograph(p)
    model.initialize(WIRE_HEIGHT_M, speed=speed_km_h * KM_H)
    # F0 is the contact force at the working height (EN 50206-1, recalled), whatever the roof
    # spring: F0 + F_aero, where all springs unstrained would give expected_static_force.
    expected = uplift(p, speed_km_h * KM_H)
    assert model.contact_force == pytest.approx(expected, rel=STATIC_RTOL)
    # ... because the roof spring is preloaded so as to be unstrained in this equilibrium.
    preload = roof_preload(p, speed_km_h * KM_H)
    assert model.roof_preload == pytest.approx(preload, rel=STATIC_RTOL)
    assert p.stiffness_N_per_m[-1] * model.displacements[-1] == pytest.approx(
        preload, rel=STATIC_RTOL)
    # The penalty spring holds the head above the wire by f_c / k_s.
    assert model.head_height - WIRE_HEIGHT_M == pytest.approx(
        expected / p.contact_stiffness_N_per_m, rel=STATIC_RTOL)
    assert model.head_velocity == 0.0


@pytest.mark.parametrize("speed_km_h", [0.0, 300.0])
def test_soft_roof_spring_gives_static_plus_aerodynamic_force(speed_km_h):
    p = load_preset("dsa380")
    model = LumpedPantograph(p)
    model.initialize(WIRE_HEIGHT_M, speed=speed_km_h * KM_H)
    uplift = p.static_force_N + p.aerodynamic_force(speed_km_h * KM_H)
    assert model.contact_force == pytest.approx(uplift, rel=SOFT_ROOF_RTOL)


def test_contact_force_settles_to_statics_after_speed_change():
    # The well-damped benchmark set (head mode decays at ~3 /s) with the dsa380 aerodynamic law
    # on its upper frame.
    p = load_preset("benchmark-3mass").replace(aero_coefficients=(0.00095, 0.0017, -0.2),
                                               aero_mass_index=1)
    model = LumpedPantograph(p)
    model.initialize(WIRE_HEIGHT_M, speed=0.0)
    speed = 300.0 * KM_H
    for _ in range(3000):
        model.step(2e-3, WIRE_HEIGHT_M, 0.0, speed)
    # The preload stays that of the start (speed 0): the force moves from F0 + F_aero(0) by the
    # share of the aerodynamic change that reaches the wire.
    expected = uplift(p, 0.0) + expected_static_force(p, speed) - expected_static_force(p, 0.0)
    assert model.contact_force == pytest.approx(expected, rel=SETTLED_RTOL)


def test_series_wire_stiffness_from_matrices_is_the_chain_in_series():
    for name in ("en50318-2002", "dsa380", "benchmark-3mass"):
        p = load_preset(name)
        assert wire_stiffness(p) == pytest.approx(
            series(p.contact_stiffness_N_per_m, *p.stiffness_N_per_m), rel=CONDITIONED_RTOL)


@pytest.mark.parametrize("name, speed_km_h", [("en50318-2002", 0.0), ("benchmark-3mass", 0.0),
                                              ("benchmark-3mass+aero", 300.0)])
@pytest.mark.parametrize("dz", [0.05, -0.05])
def test_wire_held_off_the_initial_height_moves_force_by_series_stiffness(name, speed_km_h, dz):
    # Away from the working height the roof spring acts with its stiffness: holding the wire dz
    # higher settles the force at F0 + F_aero - k_eff dz. The wire moves slowly (1 s ramp, no loss
    # of contact); the statics do not depend on the step, so long steps are used. Slowest decay
    # 0.76 /s (en50318-2002; 4.0 /s benchmark-3mass): the ~1 N transient left by the ramp is
    # below 1e-7 N after 30 s.
    p = load_preset(name.removesuffix("+aero"))
    if name.endswith("+aero"):
        p = p.replace(aero_coefficients=(0.00095, 0.0017, -0.2), aero_mass_index=1)
    speed = speed_km_h * KM_H
    model = LumpedPantograph(p, max_substep=5e-3)
    model.initialize(WIRE_HEIGHT_M, speed=speed)
    dt, ramp = 5e-3, 1.0

    def wire(t):
        return WIRE_HEIGHT_M + dz * min(t / ramp, 1.0)

    for n in range(int(round(30.0 / dt))):
        model.step(dt, wire(n * dt), 0.0, speed, wire_height_end=wire((n + 1) * dt))
        assert model.contact_force > 0.0
    expected = uplift(p, speed) - wire_stiffness(p) * dz
    assert model.contact_force == pytest.approx(expected, rel=SETTLED_RTOL)
    # The change itself, to a tolerance relative to it (SETTLED_RTOL of ~120 N is ~1e-4 N).
    assert uplift(p, speed) - model.contact_force == pytest.approx(
        wire_stiffness(p) * dz, rel=1e-4)


@pytest.mark.parametrize("name", ["en50318-2002", "benchmark-3mass", "dsa380"])
@pytest.mark.parametrize("dz", [0.06, -0.02])
def test_working_height_fixes_where_the_static_force_is_f0(name, dz):
    """Initialised against a wire dz above its working height, a pantograph starts with the
    static force it would settle to there: F0 + F_aero - k_eff dz (the same statics as the
    held-wire test above, without the transient)."""
    p = load_preset(name)
    speed = 300.0 * KM_H
    model = LumpedPantograph(p)
    model.initialize(WIRE_HEIGHT_M + dz, speed=speed, working_height=WIRE_HEIGHT_M)
    expected = uplift(p, speed) - wire_stiffness(p) * dz
    assert model.contact_force == pytest.approx(expected, rel=1e-10)
    # and it stays there: it is an equilibrium
    for _ in range(200):
        model.step(1e-3, WIRE_HEIGHT_M + dz, 0.0, speed)
    assert model.contact_force == pytest.approx(expected, rel=1e-9)


# -- (d) loss of contact -----------------------------------------------------------------------

def test_wire_running_away_leaves_head_behind_then_recontact():
    p = load_preset("benchmark-3mass")
    model = LumpedPantograph(p)
    model.initialize(WIRE_HEIGHT_M)
    dt, rise_speed, rise_time = 1e-3, 1.0, 0.03     # wire up 30 mm at 1 m/s, then held

    def wire(t):
        return WIRE_HEIGHT_M + rise_speed * min(t, rise_time)

    forces, gaps = [], []
    for n in range(4000):                           # 4 s: impacts, then decay at >= 4 /s
        t0, t1 = n * dt, (n + 1) * dt
        model.step(dt, wire(t0), 0.0, 0.0, wire_height_end=wire(t1))
        forces.append(model.contact_force)
        gaps.append(model.head_height - wire(t1))
    forces, gaps = np.array(forces), np.array(gaps)
    separated = gaps < 0.0
    assert separated[:40].any(), "the head should fall behind the rising wire"
    assert np.all(forces[separated] == 0.0), "no force without contact (seed Eq. (11))"
    np.testing.assert_allclose(forces[~separated], p.contact_stiffness_N_per_m * gaps[~separated],
                               rtol=1e-9)
    first_loss = int(np.argmax(separated))
    assert (forces[first_loss:] > 0.0).any(), "the head should catch up and touch again"
    # Settled on the raised wire: the statics with the wire 30 mm above the reference, under F0
    # and the roof preload P (model.py, "Static uplift convention").
    mass, _, stiffness = contact_matrices(p)
    raised = np.array([p.contact_stiffness_N_per_m * 0.03, 0.0,
                       p.static_force_N + roof_preload(p, 0.0)])
    u = np.linalg.solve(stiffness, raised)
    expected = p.contact_stiffness_N_per_m * (u[0] - 0.03)
    assert forces[-1] == pytest.approx(expected, rel=SETTLED_RTOL)
    assert forces[-1] == pytest.approx(uplift(p, 0.0) - wire_stiffness(p) * 0.03, rel=SETTLED_RTOL)


# -- (e) state ---------------------------------------------------------------------------------

def drive(model, n_steps: int, start: int) -> list[tuple]:
    out = []
    for n in range(start, start + n_steps):
        w0 = WIRE_HEIGHT_M + 0.01 * math.sin(2 * math.pi * 2.0 * n * 1e-3)
        w1 = WIRE_HEIGHT_M + 0.01 * math.sin(2 * math.pi * 2.0 * (n + 1) * 1e-3)
        model.step(1e-3, w0, 0.0, 80.0, wire_height_end=w1)
        out.append((model.time, model.contact_force, model.head_height, model.head_velocity,
                    *model.displacements, *model.velocities))
    return out


def test_state_rollback_is_bit_identical():
    model = LumpedPantograph(load_preset("dsa380"))
    model.initialize(WIRE_HEIGHT_M, speed=80.0)
    drive(model, 100, 0)
    state = model.get_state()
    first = drive(model, 200, 100)
    model.set_state(state)
    second = drive(model, 200, 100)
    model.set_state(state)                      # the same snapshot serves twice
    third = drive(model, 200, 100)
    assert first == second == third             # exact equality, no tolerance


def test_state_restores_the_roof_preload_bit_identically():
    # The preload depends on the speed at initialize (dsa380's aerodynamic force acts on the
    # upper frame): a snapshot of a model started at 0 km/h, restored into one started at
    # 300 km/h, must behave as the first one, exactly. So must a snapshot rebuilt field by field
    # (the public constructor, not get_state).
    p = load_preset("dsa380")
    a, b = LumpedPantograph(p), LumpedPantograph(p)
    a.initialize(WIRE_HEIGHT_M, speed=0.0)
    b.initialize(WIRE_HEIGHT_M, speed=300.0 * KM_H)
    assert a.roof_preload != b.roof_preload
    drive(a, 50, 0)
    state = a.get_state()
    b.set_state(state)
    assert b.roof_preload == a.roof_preload == state.roof_preload
    rebuilt = PantographState(**{f.name: getattr(state, f.name)
                                 for f in dataclasses.fields(PantographState)})
    c = LumpedPantograph(p)
    c.set_state(rebuilt)
    assert drive(a, 200, 50) == drive(b, 200, 50) == drive(c, 200, 50)


def reference_substeps(p, u, v, a, contact, force, gaps, h):
    """The Newmark sub-steps written with whole arrays, as in model.py's comment: the model's
    unrolled float code must round exactly as this does."""
    mass, damping, stiffness = system_matrices(p)
    head = np.zeros_like(stiffness)
    head[0, 0] = p.contact_stiffness_N_per_m
    k_eff = stiffness + (4.0 / h**2) * mass + (2.0 / h) * damping
    inv_free, inv_contact = np.linalg.inv(k_eff), np.linalg.inv(k_eff + head)
    masses = np.diag(mass).copy()
    for gap in gaps:
        rhs = force - stiffness @ u + masses * ((4.0 / h) * v + a) + damping @ v
        for _ in range(2):
            if contact:
                shifted = rhs.copy()
                shifted[0] -= p.contact_stiffness_N_per_m * (u[0] - gap)
                du = inv_contact @ shifted
            else:
                du = inv_free @ rhs
            penetration = (u[0] + du[0]) - gap
            if (penetration >= 0.0) == contact:
                break
            contact = not contact
        u, v, a = u + du, (2.0 / h) * du - v, (4.0 / h**2) * (du - h * v) - a
    return u, v, a, contact


@pytest.mark.parametrize("name", ["en50318-2002", "benchmark-3mass"])
def test_steps_follow_the_array_form(name):
    """Each step against the Newmark sub-steps written with whole arrays, from the same state:
    a step whose contact set holds is one matrix product (the sub-steps composed), equal to the
    array form to round-off; a step in which the contact switches is taken sub-step by sub-step
    by the unrolled float code, which rounds exactly as the array form does."""
    p = load_preset(name)
    model = LumpedPantograph(p, max_substep=1e-4)
    model.initialize(WIRE_HEIGHT_M)
    force = loads(p, 0.0)
    force[-1] += model.roof_preload
    w_prev, contacts, switches = WIRE_HEIGHT_M, set(), 0
    errors, scales = [0.0] * 3, [0.0] * 3
    for n in range(300):                        # a 3 cm wire jump: losses of contact, impacts
        w = WIRE_HEIGHT_M + (0.03 if 100 <= n < 200 else 0.0) + 1e-3 * math.sin(0.1 * n)
        s = model.get_state()
        gaps = [w_prev + (w - w_prev) * (k / 10) - s.reference_height for k in range(1, 11)]
        u, v, a, contact = reference_substeps(p, s.displacements, s.velocities, s.accelerations,
                                              s.in_contact, force, gaps, 1e-3 / 10)
        model.step(1e-3, w_prev, 0.0, 0.0, wire_height_end=w)
        after = model.get_state()
        assert after.in_contact == contact
        if contact != s.in_contact:  # switched within the step: the sub-step code, exactly
            switches += 1
            assert (after.displacements.tobytes(), after.velocities.tobytes(),
                    after.accelerations.tobytes()) == (u.tobytes(), v.tobytes(), a.tobytes())
        for i, (got, want) in enumerate(((after.displacements, u), (after.velocities, v),
                                         (after.accelerations, a))):
            errors[i] = max(errors[i], float(np.max(np.abs(got - want))))
            scales[i] = max(scales[i], float(np.max(np.abs(want))))
        contacts.add(contact)
        w_prev = w
    assert contacts == {True, False} and switches >= 2
    for error, scale in zip(errors, scales):  # relative to each quantity's scale in the run
        assert error <= PANTOGRAPH_STEP_REL * scale


def test_contact_force_of_a_held_contact_step_matches_the_substeps():
    """The contact force after a step in contact (k_s times the last sub-step's penetration)
    from the composed step equals the sub-step recursion's to round-off."""
    p = load_preset("en50318-2002")
    model = LumpedPantograph(p)
    model.initialize(WIRE_HEIGHT_M, speed=300.0 * KM_H)
    force = loads(p, 300.0 * KM_H)
    force[-1] += model.roof_preload
    for n in range(50):
        w = WIRE_HEIGHT_M + 2e-4 * math.sin(0.3 * n)  # 6 cm/s: the head follows
        s = model.get_state()
        gaps = [s.wire_height + (w - s.wire_height) * (k / 10) - s.reference_height
                for k in range(1, 11)]
        u, _, _, contact = reference_substeps(p, s.displacements, s.velocities, s.accelerations,
                                              s.in_contact, force, gaps, 1e-3 / 10)
        model.step(1e-3, s.wire_height, 0.0, 300.0 * KM_H, wire_height_end=w)
        assert contact and model.in_contact
        want = p.contact_stiffness_N_per_m * (u[0] - gaps[-1])
        assert abs(model.contact_force - want) <= PANTOGRAPH_STEP_REL * abs(want)


def test_state_is_an_independent_copy():
    model = LumpedPantograph(load_preset("dsa380"))
    model.initialize(WIRE_HEIGHT_M)
    state = model.get_state()
    before = state.displacements.copy()
    drive(model, 10, 0)
    np.testing.assert_array_equal(state.displacements, before)
    with pytest.raises(ValueError):
        state.displacements[0] = 1.0            # read-only snapshot
    wrong = LumpedPantograph(load_preset("en50318-2002"))
    with pytest.raises(ValueError, match="displacements"):
        wrong.set_state(state)


# -- (f) ramped inputs -------------------------------------------------------------------------

def test_ramped_input_converges_to_substep_reference_at_second_order():
    p = load_preset("benchmark-3mass")
    substep, amplitude, freq, duration = 1e-4, 0.005, 3.0, 0.48

    def wire(t):
        return WIRE_HEIGHT_M + amplitude * math.sin(2 * math.pi * freq * t)

    def run(macro: int, ramp: bool) -> np.ndarray:
        """Contact force every 3.2 ms with macro steps of `macro` sub-steps."""
        model = LumpedPantograph(p, max_substep=substep)
        model.initialize(WIRE_HEIGHT_M)
        out, n_steps, every = [], int(round(duration / (macro * substep))), 32 // macro
        for n in range(n_steps):
            t0, t1 = n * macro * substep, (n + 1) * macro * substep
            model.step(macro * substep, wire(t0), 0.0, 0.0,
                       wire_height_end=wire(t1) if ramp else None)
            assert model.contact_force > 0.0
            if (n + 1) % every == 0:
                out.append(model.contact_force)
        return np.array(out)

    reference = run(1, ramp=True)               # inputs exact at every sub-step
    macros = [32, 16, 8, 4]
    ramp_err = [np.sqrt(np.mean((run(m, True) - reference) ** 2)) for m in macros]
    held_err = [np.sqrt(np.mean((run(m, False) - reference) ** 2)) for m in macros]
    assert all(h > 10 * r for h, r in zip(held_err, ramp_err)), (held_err, ramp_err)

    def slope(errors):
        return np.polyfit(np.log(macros), np.log(errors), 1)[0]

    # Linear interpolation of a smooth input is second order, holding it first order.
    assert 1.8 < slope(ramp_err) < 2.2, ramp_err
    assert 0.8 < slope(held_err) < 1.2, held_err


# -- (g) user errors ---------------------------------------------------------------------------

BASE = dict(masses_kg=(7.2, 15.0), stiffness_N_per_m=(4200.0, 50.0), damping_Ns_per_m=(10.0, 90.0),
            static_force_N=120.0, contact_stiffness_N_per_m=5e4)


@pytest.mark.parametrize("change, key", [
    (dict(masses_kg=(7.2, -1.0)), "masses_kg[1]"),
    (dict(masses_kg=(7.2, 0.0)), "masses_kg[1]"),
    (dict(masses_kg=(1.0, 2.0, 3.0, 4.0)), "masses_kg"),
    (dict(masses_kg=("7.2", 15.0)), "masses_kg[0]"),
    (dict(stiffness_N_per_m=(4200.0,)), "stiffness_N_per_m"),
    (dict(damping_Ns_per_m=(-1.0, 90.0)), "damping_Ns_per_m[0]"),
    (dict(static_force_N=float("nan")), "static_force_N"),
    (dict(static_force_N=-5.0), "static_force_N"),
    (dict(contact_stiffness_N_per_m=0.0), "contact_stiffness_N_per_m"),
    (dict(aero_coefficients=(1.0, 0.0)), "aero_coefficients"),
    (dict(aero_coefficients=(0.001, 0.0, 0.0)), "aero_mass_index"),
    (dict(aero_coefficients=(0.001, 0.0, 0.0), aero_mass_index=2), "aero_mass_index"),
    (dict(source=""), "source"),
])
def test_bad_parameters_name_the_parameter(change, key):
    with pytest.raises(PantographParameterError) as info:
        load_params({**BASE, **change})
    assert info.value.key == key
    assert str(info.value).startswith(key + ":")
    with pytest.raises(PantographParameterError, match=re.escape(key)):
        load_preset("en50318-2002").replace(**change)


def test_replace_rejects_unknown_parameter():
    with pytest.raises(PantographParameterError, match="stiffnes_N_per_m"):
        load_preset("dsa380").replace(stiffnes_N_per_m=(1.0, 2.0, 3.0))


def test_toml_file_errors_name_file_and_key(tmp_path):
    good = tmp_path / "pan.toml"
    good.write_text('preset = "dsa380"\nstatic_force_N = 90.0\n')
    params = load_params(good)
    assert params.static_force_N == 90.0 and "overridden: static_force_N" in params.source
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('preset = "dsa380"\nstatic_force = 90.0\n')
    with pytest.raises(PantographParameterError, match=r"unknown\.toml: static_force:") as info:
        load_params(unknown)
    assert info.value.path == str(unknown) and info.value.key == "static_force"
    broken = tmp_path / "broken.toml"
    broken.write_text("masses_kg = [7.2, \n")
    with pytest.raises(PantographParameterError, match=r"broken\.toml: not valid TOML"):
        load_params(broken)
    missing = tmp_path / "missing.toml"
    missing.write_text("masses_kg = [7.2, 15.0]\n")
    with pytest.raises(PantographParameterError,
                       match=r"missing\.toml: stiffness_N_per_m: missing"):
        load_params(missing)
    with pytest.raises(PantographParameterError, match="cannot read"):
        load_params(tmp_path / "absent.toml")


def test_wbl85_is_documented_but_not_invented():
    assert "wbl85" not in list_presets()
    assert "wbl85" in list_presets(include_unavailable=True)
    with pytest.raises(PantographParameterError) as info:
        load_preset("wbl85")
    message = str(info.value)
    for words in ("not available", "three-mass", "dsa380"):
        assert words in message
    with pytest.raises(PantographParameterError, match="unknown pantograph preset"):
        load_preset("nonesuch")


def test_model_input_errors():
    model = LumpedPantograph(load_preset("dsa380"))
    with pytest.raises(RuntimeError, match="initialize"):
        model.step(1e-3, WIRE_HEIGHT_M, 0.0, 0.0)
    model.initialize(WIRE_HEIGHT_M)
    with pytest.raises(ValueError, match="dt"):
        model.step(0.0, WIRE_HEIGHT_M, 0.0, 0.0)
    with pytest.raises(ValueError, match="wire_height"):
        model.step(1e-3, float("nan"), 0.0, 0.0)
    with pytest.raises(ValueError, match="max_substep"):
        LumpedPantograph(load_preset("dsa380"), max_substep=-1.0)


# -- pinned: presets against the reference data ------------------------------------------------

@pytest.mark.skipif(not REFERENCE_DIR.is_dir(), reason="shared/reference not present")
def test_presets_match_reference_data():
    with open(REFERENCE_DIR / "pantographs.toml", "rb") as f:
        reference = tomllib.load(f)
    with open(REFERENCE_DIR / "en50318_2002.toml", "rb") as f:
        en50318 = tomllib.load(f)
    for preset, table in [("dsa380", "dsa380"), ("en50318-2002", "en50318_2002"),
                          ("benchmark-3mass", "benchmark_3mass")]:
        p = load_preset(preset)
        for key in ("masses_kg", "stiffness_N_per_m", "damping_Ns_per_m"):
            assert list(getattr(p, key)) == reference[table][key], (preset, key)
        if "static_force_N" in reference[table]:
            assert p.static_force_N == reference[table]["static_force_N"]
    p = load_preset("en50318-2002")
    assert p.static_force_N == en50318["open_values"]["uplift_force_N"]
    assert p.contact_stiffness_N_per_m == en50318["open_values"]["contact_stiffness_N_per_m"]
    assert load_preset("dsa380").aero_coefficients == (0.00095, 0.0017, -0.2)


def test_step_against_a_compliant_wire_solves_the_contact_implicitly():
    """Against a wire that answers w_end = w_free + g f_end (a catenary's step prediction) the
    pantograph settles to the static solution of the two springs in series:
    f = (F0 - k_eff (w_free - h_w)) / (1 + k_eff g); and each step's end force and end height
    satisfy the wire's law exactly."""
    p = load_preset("en50318-2002")
    model = LumpedPantograph(p, max_substep=1e-3)
    model.initialize(WIRE_HEIGHT_M, speed=0.0)
    g, w_free = 4.0e-4, WIRE_HEIGHT_M + 0.01
    w = WIRE_HEIGHT_M
    for _ in range(20000):
        w_end = model.step_against(1e-3, w, 0.0, 0.0, w_free, g)
        assert w_end == pytest.approx(w_free + g * model.contact_force, abs=1e-9)
        w = w_end
    k_eff = wire_stiffness(p)
    expected = (uplift(p, 0.0) - k_eff * 0.01) / (1 + k_eff * g)
    assert model.contact_force == pytest.approx(expected, rel=1e-6)


def test_step_against_takes_the_full_trials_numbers_with_the_affine_second_trial(monkeypatch):
    """step_against's second trial is the first one's affine output moved along the height
    ramp (in contact, no switch), else a full trial: over a wire that lifts the head off and
    lets it land again (contact lost and regained, steps with a switch), the forces, heights
    and states are the full trials' to round-off, and the affine path is taken most of the
    time."""
    p = load_preset("en50318-2002")

    def run(affine: bool):
        model = LumpedPantograph(p, max_substep=1e-3)
        model.initialize(WIRE_HEIGHT_M, speed=0.0)
        if not affine:
            monkeypatch.setattr(model, "_end_height_moved", lambda *a: False)
        taken, out = [0], []
        if affine:
            real = model._end_height_moved

            def counted(*a):
                ok = real(*a)
                taken[0] += ok
                return ok
            monkeypatch.setattr(model, "_end_height_moved", counted)
        w = WIRE_HEIGHT_M
        for i in range(3000):  # a wire that jumps up 8 cm at 4 Hz: the head leaves it
            w_free = WIRE_HEIGHT_M + 0.04 * (1.0 + np.sign(np.sin(2 * np.pi * 4.0 * i * 1e-3)))
            w = model.step_against(1e-3, w, 0.0, 0.0, w_free, 2.0e-4)
            out.append((model.contact_force, model.head_height, w, model.in_contact))
        return np.array(out, float), taken[0]

    full, _ = run(False)
    fast, taken = run(True)
    assert not full[:, 3].all() and full[:, 3].any()  # contact lost and regained
    assert taken > 2000
    np.testing.assert_allclose(fast[:, :3], full[:, :3], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast[:, 3], full[:, 3])
