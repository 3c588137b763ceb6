"""What a scenario asks of the models, checked before anything runs: the line (preset or file)
and the built-in pantographs through the model cores' own checks (`slaves.cores.check`: the
orchestrator never imports the model packages), the evaluation section against the line and
the run, and the run's ends against the line. Values the physics does not cover well run but
warn: a speed above 70 % of the contact wire's wave speed, a negative pre-sag.

Call order: `check_models(scenario)` -> (problems, warnings), each naming the key.
"""

from __future__ import annotations

from ..slaves.cores import check
from .events import SpeedEvent
from .parse import Scenario

# v/c above which the contact force grows fast (the Doppler factor (1 + v/c)/(1 - v/c) exceeds
# 5.7) and the usual design practice for catenaries, keeping v below 70 % of c, is left
WAVE_SPEED_WARNING = 0.7


def _line_check(scenario: Scenario) -> tuple[list[str], dict]:
    """The catenary core's check of the scenario's line: (problems, line facts)."""
    cat = dict(scenario.catenary)
    cat.setdefault("time_step_s", scenario.time_step_s)
    return check("catenary", cat)


def support_count(scenario: Scenario) -> int:
    """How many supports the scenario's line has (0 if its line cannot be read): the support
    channels Catenary.fmu needs for the run."""
    return len(_line_check(scenario)[1].get("support_x_m", ()))


def check_models(scenario: Scenario) -> tuple[list[str], list[str]]:
    problems, warnings = [], []
    found, line = _line_check(scenario)
    problems += [f"[line]: {p}".replace(":\n  - ", ": ").replace("\n  - ", "; ") for p in found]
    for k, pan in enumerate(scenario.pantographs):
        if "fmu" not in pan:
            config = {key: v for key, v in pan.items() if key != "offset_m"}
            problems += [f"pantograph[{k + 1}]: {p}" for p in check("pantograph", config)[0]]
    if not line:
        return problems, warnings
    supports = line["support_x_m"]
    end = _end(scenario)
    first, last = scenario.evaluation_spans
    n_spans = len(supports) - 1
    if not 1 <= first <= last <= n_spans:
        problems.append(f"evaluation.spans: expected spans between 1 and {n_spans} (the line "
                        f"has {n_spans}), got {[first, last]}")
    else:
        section = (supports[first - 1], supports[last])
        for k, pan in enumerate(scenario.pantographs):
            off = pan.get("offset_m", 0.0)
            runs = (scenario.start_m - off, None if end is None else end - off)
            if runs[0] > section[0] or (runs[1] is not None and runs[1] < section[1]):
                shown = f"{runs[0]:g}..{runs[1]:g}" if runs[1] is not None else f"{runs[0]:g}.."
                problems.append(
                    f"evaluation.spans {[first, last]} = x {section[0]:g}..{section[1]:g} m: "
                    f"pantograph {k + 1} runs x {shown} m; expected the section inside the run "
                    "(move run.start_m / end_m or the spans)")
    if end is not None and end > supports[-1]:
        problems.append(f"run: the leading pantograph would run to x = {end:g} m, beyond the "
                        f"line's end at {supports[-1]:g} m")
    speeds = [scenario.speed_m_s] + [e.speed_m_s for e in scenario.events
                                     if isinstance(e, SpeedEvent)]
    c = line["wave_speed_m_s"]
    if max(speeds) > WAVE_SPEED_WARNING * c:
        warnings.append(f"run.speed_km_h: {max(speeds) * 3.6:g} km/h is "
                        f"{100 * max(speeds) / c:.0f} % of the contact wire's wave speed "
                        f"({c * 3.6:.0f} km/h); above {100 * WAVE_SPEED_WARNING:.0f} % the "
                        "contact force grows fast (design practice keeps v below 70 % of c); "
                        "it runs")
    presag = line.get("presag_per_mille")
    if presag is not None and presag < 0:
        warnings.append(f"line.presag_per_mille: {presag:g} is negative (the wire rises to "
                        "mid-span; the steady arms then pull down): it runs, but is it meant?")
    return problems, warnings


def _end(scenario: Scenario) -> float | None:
    """Where the leading pantograph stops (None when a timed run has speed events)."""
    if scenario.end_m is not None:
        return scenario.end_m
    if any(isinstance(e, SpeedEvent) for e in scenario.events):
        return None
    return scenario.start_m + scenario.speed_m_s * scenario.end_time_s
