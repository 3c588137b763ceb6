"""Runs made in code for the tests: a scenario in code through the direct driver, our FMUs
opened as slaves and run by the master's execution (so a test can reach into the system), or a
catenary core driven by a prescribed moving force."""

from __future__ import annotations

import numpy as np

from orchestrator.master.execution import Execution
from orchestrator.master.fmu_system import FmuSystem
from orchestrator.runs.drivers import run_scenario
from orchestrator.scenario import scenario_in_code
from orchestrator.slaves.opening import open_slave


def direct_run(catenary, pantographs, **run):
    """The time series of the direct (monolithic) driver; `run`: speed_m_s, start_m, end_m,
    time_step_s, events, ... (scenario_in_code's keywords)."""
    outcome = run_scenario(scenario_in_code(catenary=catenary, pantographs=pantographs, **run),
                           "direct")
    if outcome.status != "done":
        raise RuntimeError(outcome.error)
    return outcome.ts


def direct_and_in_process(scenario_path):
    """(scenario, direct outcome, in-process outcome) of a scenario file run by the direct
    driver and by our FMUs' slaves in-process (the FMUs prepared as a run prepares them)."""
    from orchestrator.runs.fmus import fmu_dir, prepare_fmus
    from orchestrator.scenario import load_run_scenario

    scenario, _ = load_run_scenario(scenario_path)
    direct = run_scenario(scenario, "direct")
    in_process = run_scenario(scenario, "in-process",
                              prepare_fmus(fmu_dir(), len(scenario.pantographs)))
    return scenario, direct, in_process


def fmu_execution(catenary_fmu, catenary_parameters, pantographs, **run):
    """(Execution, FmuSystem) of Catenary.fmu and pantograph FMUs: `pantographs` is a list of
    (fmu path, its parameters, offset_m); the caller closes the system."""
    cat = open_slave(catenary_fmu, "catenary")
    pans = [open_slave(fmu, f"pantograph_{k + 1}") for k, (fmu, _, _) in enumerate(pantographs)]
    system = FmuSystem(cat, pans, catenary_parameters, [p for _, p, _ in pantographs])
    scenario = scenario_in_code(catenary={}, pantographs=[{"offset_m": o}
                                                          for _, _, o in pantographs], **run)
    return Execution(scenario, system), system


def fmu_run(catenary_fmu, catenary_parameters, pantographs, compliant=None, **run):
    """The time series of an FMU run (see fmu_execution); `compliant` overrides whether the
    pantographs are taken to solve the contact themselves."""
    execution, system = fmu_execution(catenary_fmu, catenary_parameters, pantographs, **run)
    try:
        if compliant is not None:
            system.compliant = compliant
        return execution.run()
    finally:
        system.close()


def drive_moving_force(dyn, n, x0, speed=80.0, dt=1e-3):
    """A catenary core under one moving force with a large swing (slackens droppers near it):
    wire height and velocity at the force, support uplift and the number of slack droppers,
    every step, as an (n, ...) array."""
    x, f = np.array([x0]), np.array([150.0])
    dyn.initialize(x, f)
    out = []
    for i in range(n):
        x1 = x + speed * dt
        f1 = np.array([150.0 + 120.0 * np.sin(0.05 * (i + 1))])
        dyn.step(dt, x, x1, f, f1)
        out.append(np.concatenate([dyn.wire_height(x1), dyn.wire_velocity(x1),
                                   dyn.support_uplift(), [dyn.slack.sum()]]))
        x, f = x1, f1
    return np.array(out)
