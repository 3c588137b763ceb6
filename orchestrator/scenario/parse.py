"""Scenario files (TOML): plain data, validated in one place before anything runs.

A scenario says which line (a preset or a line definition file, pre-sag, tensions), which
pantographs (a preset and parameter overrides, their offsets along the train), the run (speed,
start and end position of the leading pantograph, time step, element length) and the evaluation
(spans, filter). Every problem of a file is reported at once, each naming the file, the key and
what was expected (`ScenarioError`).

    [line]        preset = "en50318-2002" | file = "my-line.toml"; presag_per_mille,
                  contact_wire_tension_N, messenger_wire_tension_N (0 = the line's),
                  contact_wire_shape ("sagging" | "straight" between droppers; the line's)
    [[pantograph]] preset = "..."; offset_m; any pantograph parameter to override
                  or a vendor FMU: fmu = "Vendor.fmu" (relative to the scenario file);
                  map = { wire_height = "z_wire", ... }; parameters = { ... }; offset_m
    [run]         speed_km_h; start_m; one of end_m (where the leading pantograph stops),
                  length_m (the distance it runs) or end_time_s (the run's duration);
                  time_step_s; element_length_m; rho_inf; catenary_model (full: the
                  finite-element reference, modal: taut modes, window: the full mesh in a
                  window moving with the pantographs; docs/fast_catenary.md);
                  algorithm (auto | predicted-implicit | implicit | predicted-explicit |
                  jacobi | gauss-seidel | extrapolation)
    [evaluation]  spans = [5, 6] (1-based, inclusive); cutoff_hz = 20
    [[event]]     time_s; speed_km_h or uplift_change_N; pantograph (1-based, for the uplift;
                  default every one); ramp_s (0: a step change). See orchestrator/master/schedule.py.
    [output]      record = ["pantograph_1.head_velocity", "catenary.support_3.uplift", ...]:
                  further FMU variables ("instance.variable") recorded at every tick
    [sources]     "section.key" = "status: where the value comes from"

`run.element_length_m` defaults to 1 m for every driver (docs/convergence.md: halving it moves
the standard deviation by less than 1 %).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..problems import InputProblems
from .events import SpeedEvent, UpliftEvent
from .pantographs import pantograph_problems

DEFAULT_ELEMENT_LENGTH_M = 1.0
STATUSES = ("verified", "reproduced", "recalled", "derived", "chosen")


class ScenarioError(InputProblems):
    """A scenario that cannot run: every problem of the file, each naming the key."""

    kind = "scenario"


@dataclass(frozen=True)
class Scenario:
    name: str
    origin: str
    catenary: Mapping[str, Any]  # for the catenary core factory
    pantographs: tuple[Mapping[str, Any], ...]  # each with offset_m and the pantograph config
    speed_m_s: float
    start_m: float
    end_m: float | None  # None when the run ends at end_time_s
    time_step_s: float
    evaluation_spans: tuple[int, int]
    cutoff_hz: float
    algorithm: str = "auto"  # the FMU master's coupling algorithm
    events: tuple = ()  # SpeedEvent / UpliftEvent, in file order
    record: tuple[str, ...] = ()  # further FMU variables to record, "instance.variable"
    end_time_s: float | None = None
    sources: Mapping[str, str] = field(default_factory=dict)
    data: Mapping[str, Any] = field(default_factory=dict)  # as read, for the run record
    warnings: tuple[str, ...] = ()  # values that run but deserve a look (scenario.checks)

    @property
    def speed_km_h(self) -> float:
        return self.speed_m_s * 3.6


_LINE_KEYS = {"preset", "file", "presag_per_mille", "contact_wire_tension_N",
              "messenger_wire_tension_N", "contact_wire_shape"}
_RUN_KEYS = {"speed_km_h", "start_m", "end_m", "length_m", "end_time_s", "time_step_s",
             "element_length_m", "rho_inf", "catenary_model",
             "algorithm"}
# the finite-element reference, the modal fast path, the full mesh in a moving window
CATENARY_MODELS = ("full", "modal", "window")
ALGORITHM_NAMES = ("auto", "predicted-implicit", "implicit", "predicted-explicit", "jacobi",
                   "gauss-seidel", "extrapolation")
_EVAL_KEYS = {"spans", "cutoff_hz"}
_EVENT_KEYS = {"time_s", "speed_km_h", "uplift_change_N", "pantograph", "ramp_s"}
_OUTPUT_KEYS = {"record"}
_SECTIONS = ("scenario", "line", "pantograph", "run", "evaluation", "event", "output", "sources")


def load_scenario(path: str | Path) -> Scenario:
    path = Path(path)
    return parse_scenario(read_scenario_data(path), origin=str(path), base_dir=path.parent)


def read_scenario_data(path: str | Path) -> dict:
    """A scenario file's TOML data; a missing, unreadable or malformed file is a ScenarioError."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(str(path), ["no such file"]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), [f"not valid TOML: {exc}"]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), [f"cannot be read: {getattr(exc, 'strerror', '') or exc}"]
                            ) from None


def parse_scenario(data: Mapping[str, Any], origin: str = "<memory>",
                   base_dir: Path | None = None) -> Scenario:
    p: list[str] = []
    for key in data:
        if key not in _SECTIONS:
            p.append(f"[{key}]: unknown section (expected {', '.join(_SECTIONS)})")

    def table(name):
        value = data.get(name, {})
        if not isinstance(value, Mapping):
            p.append(f"[{name}]: expected a table")
            return {}
        return value

    def unknown(section, tab, allowed):
        for key in tab:
            if key not in allowed:
                p.append(f"{section}.{key}: unknown key (expected one of "
                         f"{', '.join(sorted(allowed))})")

    def number(section, tab, key, default=None, positive=False, nonneg=False):
        if key not in tab:
            if default is None:
                p.append(f"{section}.{key}: missing (expected a number)")
            return default
        v = tab[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            p.append(f"{section}.{key}: expected a finite number, got {v!r}")
            return default
        if positive and not v > 0:
            p.append(f"{section}.{key}: expected a positive number, got {v!r}")
        if nonneg and v < 0:
            p.append(f"{section}.{key}: expected a number >= 0, got {v!r}")
        return float(v)

    meta = table("scenario")
    name = str(meta.get("name", Path(origin).stem))

    line = table("line")
    unknown("line", line, _LINE_KEYS)
    catenary: dict[str, Any] = {}
    if ("preset" in line) == ("file" in line):
        p.append("line: expected exactly one of preset (a line preset name) or file (a line "
                 "definition file)")
    elif "preset" in line:
        catenary["line"] = str(line["preset"])
    else:
        f = Path(str(line["file"]))
        if base_dir is not None and not f.is_absolute():
            f = base_dir / f
        if not f.exists():
            p.append(f"line.file: {str(line['file'])!r} does not exist")
        catenary["line"] = str(f)
    if "presag_per_mille" in line:
        catenary["presag_per_mille"] = number("line", line, "presag_per_mille")
    for key in ("contact_wire_tension_N", "messenger_wire_tension_N"):
        if key in line:
            catenary[key] = number("line", line, key, nonneg=True)
    if "contact_wire_shape" in line:  # its values are the catenary core's to check
        catenary["contact_wire_shape"] = line["contact_wire_shape"]

    run = table("run")
    unknown("run", run, _RUN_KEYS)
    speed = number("run", run, "speed_km_h", positive=True)
    start = number("run", run, "start_m")
    ends = [k for k in ("end_m", "length_m", "end_time_s") if k in run]
    end = end_time = None
    if len(ends) != 1:
        p.append("run: expected exactly one of end_m (where the leading pantograph stops), "
                 "length_m (how far it runs) or end_time_s (how long the run lasts), got "
                 f"{', '.join(ends) or 'none'}")
    elif ends[0] == "end_m":
        end = number("run", run, "end_m")
    elif ends[0] == "length_m":
        length = number("run", run, "length_m", positive=True)
        if length is not None and start is not None:
            end = start + length
    else:
        end_time = number("run", run, "end_time_s", positive=True)
    dt = number("run", run, "time_step_s", default=1e-3, positive=True)
    catenary["element_length_m"] = number("run", run, "element_length_m",
                                           default=DEFAULT_ELEMENT_LENGTH_M, positive=True)
    if "rho_inf" in run:
        catenary["rho_inf"] = number("run", run, "rho_inf", nonneg=True)
    if "catenary_model" in run:
        if run["catenary_model"] not in CATENARY_MODELS:
            p.append(f"run.catenary_model: expected one of {', '.join(CATENARY_MODELS)}, got "
                     f"{run['catenary_model']!r}")
        catenary["model"] = run["catenary_model"]
    algorithm = run.get("algorithm", "auto")
    if algorithm not in ALGORITHM_NAMES:
        p.append(f"run.algorithm: expected one of {', '.join(ALGORITHM_NAMES)}, got "
                 f"{algorithm!r}")
    if start is not None and end is not None and not end > start:
        p.append(f"run.end_m: expected a position beyond start_m ({start:g} m), got {end:g}")

    raw_pans = data.get("pantograph", [])
    if isinstance(raw_pans, Mapping):
        raw_pans = [raw_pans]
    if not isinstance(raw_pans, list) or not raw_pans:
        p.append("[[pantograph]]: expected at least one pantograph table")
        raw_pans = []
    pantographs = []
    for i, pan in enumerate(raw_pans):
        where = f"pantograph[{i + 1}]"
        if not isinstance(pan, Mapping):
            p.append(f"{where}: expected a table")
            continue
        pan = dict(pan)
        offset = number(where, pan, "offset_m", default=0.0, nonneg=True)
        pan.pop("offset_m", None)
        if "fmu" in pan:  # a vendor FMU, relative to the scenario file
            if not isinstance(pan["fmu"], str) or not pan["fmu"]:
                p.append(f"{where}.fmu: expected the path of a pantograph FMU (a string), got "
                         f"{pan['fmu']!r}")
            else:
                f = Path(pan["fmu"])
                if base_dir is not None and not f.is_absolute():
                    f = base_dir / f
                if f.is_dir():
                    p.append(f"{where}.fmu: {pan['fmu']!r} is a folder (resolved to {f}); "
                             "expected an .fmu file (the zip archive as the vendor ships it)")
                elif not f.is_file():
                    p.append(f"{where}.fmu: {pan['fmu']!r} does not exist (resolved to {f})")
                pan["fmu"] = str(f)
        pantographs.append({"offset_m": offset, **pan})
        p.extend(pantograph_problems(pan, where))

    ev = table("evaluation")
    unknown("evaluation", ev, _EVAL_KEYS)
    spans = ev.get("spans", [5, 6])
    if (not isinstance(spans, list) or len(spans) != 2
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 1 for s in spans)
            or spans[1] < spans[0]):
        p.append(f"evaluation.spans: expected [first, last] span numbers counted from 1, got "
                 f"{spans!r}")
        spans = [1, 1]
    cutoff = number("evaluation", ev, "cutoff_hz", default=20.0, positive=True)

    events = _events(data.get("event", []), len(pantographs), number, unknown, p)
    output = table("output")
    unknown("output", output, _OUTPUT_KEYS)
    record = output.get("record", [])
    if not (isinstance(record, list) and all(isinstance(r, str) and "." in r for r in record)):
        p.append(f"output.record: expected a list of \"instance.variable\" names (instance: "
                 f"catenary or pantograph_K), got {record!r}")
        record = []

    sources = data.get("sources", {})
    if not isinstance(sources, Mapping):
        p.append("[sources]: expected a table of \"section.key\" = \"status: source\"")
        sources = {}
    for key, text in sources.items():
        if not isinstance(text, str) or text.split(":", 1)[0].strip() not in STATUSES:
            p.append(f"sources.\"{key}\": expected \"STATUS: where from\" with STATUS one of "
                     f"{', '.join(STATUSES)}, got {text!r}")
    if p:
        raise ScenarioError(origin, p)
    return Scenario(name=name, origin=origin, catenary=catenary, pantographs=tuple(pantographs),
                    speed_m_s=speed / 3.6, start_m=start, end_m=end, time_step_s=dt,
                    evaluation_spans=(spans[0], spans[1]), cutoff_hz=cutoff, algorithm=algorithm,
                    events=tuple(events), record=tuple(record), end_time_s=end_time,
                    sources=dict(sources), data=dict(data))


def _events(raw, n_pantographs: int, number, unknown, p: list[str]) -> list:
    """The [[event]] tables as SpeedEvent / UpliftEvent; problems appended to p."""
    if isinstance(raw, Mapping):
        raw = [raw]
    if not isinstance(raw, list):
        p.append("[[event]]: expected tables ([[event]] time_s = ..., speed_km_h = ... or "
                 "uplift_change_N = ...)")
        return []
    events = []
    for i, ev in enumerate(raw):
        where = f"event[{i + 1}]"
        if not isinstance(ev, Mapping):
            p.append(f"{where}: expected a table")
            continue
        unknown(where, ev, _EVENT_KEYS)
        t = number(where, ev, "time_s", nonneg=True)
        ramp = number(where, ev, "ramp_s", default=0.0, nonneg=True)
        kinds = [k for k in ("speed_km_h", "uplift_change_N") if k in ev]
        if len(kinds) != 1:
            p.append(f"{where}: expected exactly one of speed_km_h (a new train speed) or "
                     f"uplift_change_N (a change of the static uplift), got "
                     f"{', '.join(kinds) or 'neither'}")
            continue
        if kinds[0] == "speed_km_h":
            v = number(where, ev, "speed_km_h", positive=True)
            if "pantograph" in ev:
                p.append(f"{where}.pantograph: a speed event moves the whole train; pantograph "
                         "applies to uplift_change_N only")
            if t is not None and v is not None and ramp is not None:
                events.append(SpeedEvent(t, v / 3.6, ramp))
            continue
        change = number(where, ev, "uplift_change_N")
        pans = None
        if "pantograph" in ev:
            k = ev["pantograph"]
            if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= max(n_pantographs,
                                                                                     1):
                p.append(f"{where}.pantograph: expected a pantograph number 1..{n_pantographs}, "
                         f"got {k!r}")
                continue
            pans = (k - 1,)
        if t is not None and change is not None and ramp is not None:
            events.append(UpliftEvent(t, change, pans, ramp))
    return events


def scenario_in_code(*, catenary: Mapping[str, Any], pantographs, speed_m_s: float,
                     start_m: float, end_m: float | None = None, time_step_s: float = 1e-3,
                     algorithm: str = "auto", events=(), record=(),
                     end_time_s: float | None = None, evaluation_spans=(5, 6),
                     cutoff_hz: float = 20.0, name: str = "in-code") -> Scenario:
    """A Scenario made in code (tests, benchmarks, scripts), not read from a file: `catenary`
    is the catenary core's configuration as a scenario gives it (line, presag_per_mille, ...,
    element_length_m; without it the core's own default applies), each pantograph a table
    with an optional offset_m. Not validated: for files use `parse_scenario`."""
    pans = tuple({"offset_m": float(p.get("offset_m", 0.0)),
                  **{k: v for k, v in p.items() if k != "offset_m"}} for p in pantographs)
    return Scenario(name=name, origin=f"<{name}>", catenary=dict(catenary), pantographs=pans,
                    speed_m_s=float(speed_m_s), start_m=float(start_m), end_m=end_m,
                    time_step_s=float(time_step_s), evaluation_spans=tuple(evaluation_spans),
                    cutoff_hz=float(cutoff_hz), algorithm=algorithm, events=tuple(events),
                    record=tuple(record), end_time_s=end_time_s)
