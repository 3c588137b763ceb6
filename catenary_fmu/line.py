"""Line definitions: the catenary as designed, loaded from TOML into frozen dataclasses.

A line definition says what is built (spans, wires, droppers, supports, pre-sag, anchoring); it
says nothing about how it is discretised (that is `mesh.MeshOptions`). Loading validates every
value and reports every problem of a file at once, each naming the file, the key and what was
expected (`LineDefinitionError`).

Call order: `load_line(name_or_path)` -> `LineDefinition` -> optionally `.with_presag(...)` /
`.with_tensions(...)` (which re-validate) -> `catenary.build_catenary(line, mesh_options)`.

File layout (all lengths in metres, masses in kg, forces in N; see `presets/*.toml`)::

    [line]            name, description, contact_wire_shape ("sagging" | "straight": the contact
                      wire's own weight between droppers, default "sagging"; docs/statics.md)
    [spans]           count + length_m | lengths_m, encumbrance_m (number or list per support),
                      dropper_positions_m (one list for every span | list of lists per span)
    [contact_wire]    mass_kg_per_m, tension_N, EA_N, EI_Nm2, height_m (at the supports, above rail)
    [messenger_wire]  mass_kg_per_m, tension_N, EA_N, EI_Nm2
    [dropper]         mass_kg_per_m, EA_N | stiffness_N_per_m, clamp_mass_messenger_kg,
                      clamp_mass_contact_wire_kg
    [steady_arm]      mass_kg, stiffness_N_per_m (vertical, at every contact-wire support),
                      holds_contact_wire_height (default true; false: no static vertical load)
    [messenger_support] stiffness_N_per_m ("rigid" or a number), claw_mass_kg
    [registration]    contact_wire_mass_kg                 (claw / registration clamp at the support)
    [stagger]         contact_wire_m                       (alternating +/- at successive supports)
    [presag]          per_mille + shape ("supports" | "end_droppers") | heights_at_droppers_mm
    [anchoring]       left / right = { horizontal = "fixed"|"tensioned", vertical = "fixed"|"support" }
    [damping]         rayleigh_alpha_per_s, rayleigh_beta_s (C = alpha M + beta K)
    [sources]         "section.key" = "status: where the value comes from"
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

STATUSES = ("verified", "reproduced", "recalled", "derived", "chosen")
PRESAG_SHAPES = ("supports", "end_droppers")
# "sagging": the contact wire's weight acts where it is (the wire sags a few mm between droppers,
# as a real one does); "straight": each element's weight is carried at the two droppers or
# supports around it, so the wire is straight between them (what models with a straight wire
# between droppers assume; for studies, not a default: docs/statics.md)
CONTACT_WIRE_SHAPES = ("sagging", "straight")


class LineDefinitionError(ValueError):
    """A line definition that cannot be used; the message lists every problem found."""

    def __init__(self, origin: str, problems: list[str]):
        self.origin = origin
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid line definition {origin}:\n{lines}")


@dataclass(frozen=True)
class WireSpec:
    """A tensioned wire: line density, design (horizontal) tension, axial and bending rigidity."""

    mass_kg_per_m: float
    tension_N: float
    EA_N: float
    EI_Nm2: float


@dataclass(frozen=True)
class DropperSpec:
    """Droppers: a tension-only cable. Its axial law is either EA (stiffness EA/L0, scaling with
    length) or a length-independent stiffness [N/m]; exactly one is set."""

    mass_kg_per_m: float
    EA_N: float | None
    stiffness_N_per_m: float | None
    clamp_mass_messenger_kg: float
    clamp_mass_contact_wire_kg: float


@dataclass(frozen=True)
class SupportSpec:
    """What holds the wires at every inner support (and at a 'support'-anchored end)."""

    steady_arm_mass_kg: float
    steady_arm_stiffness_N_per_m: float
    messenger_support_stiffness_N_per_m: float  # math.inf = rigid
    messenger_claw_mass_kg: float
    registration_mass_kg: float  # on the contact wire at the support
    # True: the steady arm holds the contact wire at its design height at the support (it takes
    # whatever static vertical load that needs). False: it carries no static vertical load and
    # the contact-wire height at the support is a result of form-finding.
    steady_arm_holds_height: bool = True


@dataclass(frozen=True)
class PresagSpec:
    """Contact-wire pre-sag: per mille of the span length at mid-span on a parabola through the
    supports ('supports') or through the first and last droppers ('end_droppers'), or explicit
    target heights at the droppers (metres, negative = below the support height)."""

    per_mille: float | None = 0.0
    shape: str = "supports"
    heights_at_droppers_m: tuple[float, ...] | None = None


@dataclass(frozen=True)
class DampingSpec:
    """Rayleigh damping C = alpha M + beta K (seed Eq. 10)."""

    alpha_per_s: float = 0.0
    beta_s: float = 0.0


@dataclass(frozen=True)
class AnchorSpec:
    horizontal: str = "fixed"  # "fixed" | "tensioned" (balance weight: constant pull)
    vertical: str = "fixed"  # "fixed" | "support" (steady arm and messenger support springs)


@dataclass(frozen=True)
class LineDefinition:
    name: str
    span_lengths_m: tuple[float, ...]
    encumbrance_m: tuple[float, ...]  # per support, len = spans + 1
    dropper_positions_m: tuple[tuple[float, ...], ...]  # per span, from the span start
    contact_wire: WireSpec
    messenger_wire: WireSpec
    dropper: DropperSpec
    supports: SupportSpec
    contact_wire_height_m: float
    stagger_m: float
    presag: PresagSpec
    anchor_left: AnchorSpec
    anchor_right: AnchorSpec
    damping: DampingSpec = DampingSpec()
    contact_wire_shape: str = "sagging"  # CONTACT_WIRE_SHAPES
    description: str = ""
    sources: Mapping[str, str] = field(default_factory=dict)
    origin: str = "<memory>"

    # --- derived geometry -------------------------------------------------------------------
    @property
    def n_spans(self) -> int:
        return len(self.span_lengths_m)

    @property
    def support_x_m(self) -> tuple[float, ...]:
        xs = [0.0]
        for length in self.span_lengths_m:
            xs.append(xs[-1] + length)
        return tuple(xs)

    @property
    def length_m(self) -> float:
        return self.support_x_m[-1]

    def dropper_x_m(self) -> list[list[float]]:
        """Absolute x of every dropper, per span."""
        return [[x0 + p for p in pos] for x0, pos in zip(self.support_x_m, self.dropper_positions_m)]

    def presag_targets_m(self) -> list[list[float]]:
        """Designed contact-wire height at every dropper relative to the supports, per span."""
        out = []
        for length, pos in zip(self.span_lengths_m, self.dropper_positions_m):
            if self.presag.heights_at_droppers_m is not None:
                out.append(list(self.presag.heights_at_droppers_m))
                continue
            depth = (self.presag.per_mille or 0.0) * 1e-3 * length
            if self.presag.shape == "supports":
                a, b = 0.0, length
            else:
                a, b = pos[0], pos[-1]
            mid = 0.5 * (a + b)
            half = 0.5 * (b - a)
            # parabola through (a, 0) and (b, 0) with -depth at the middle
            out.append([-depth * (1.0 - ((p - mid) / half) ** 2) if half > 0 else 0.0 for p in pos])
        return out

    # --- variants ---------------------------------------------------------------------------
    def with_presag(self, per_mille: float, shape: str | None = None) -> "LineDefinition":
        """The same line with a parabolic pre-sag of `per_mille` of each span."""
        presag = PresagSpec(per_mille=float(per_mille), shape=shape or self.presag.shape)
        return _revalidate(dataclasses.replace(self, presag=presag), "--presag")

    def with_contact_wire_shape(self, shape: str) -> "LineDefinition":
        """The same line with the contact wire sagging (its weight where it is) or straight
        between droppers (its weight carried at the droppers and supports): CONTACT_WIRE_SHAPES."""
        return _revalidate(dataclasses.replace(self, contact_wire_shape=shape),
                           "contact_wire_shape")

    def with_tensions(self, contact_wire_N: float | None = None,
                      messenger_wire_N: float | None = None) -> "LineDefinition":
        """The same line with other design tensions (None or 0 keeps the definition's value)."""
        cw, mw = self.contact_wire, self.messenger_wire
        if contact_wire_N:
            cw = dataclasses.replace(cw, tension_N=float(contact_wire_N))
        if messenger_wire_N:
            mw = dataclasses.replace(mw, tension_N=float(messenger_wire_N))
        return _revalidate(dataclasses.replace(self, contact_wire=cw, messenger_wire=mw), "--tension")


# ------------------------------------------------------------------------------------------------
# loading


def preset_names() -> list[str]:
    folder = resources.files(__package__) / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def preset_path(name: str) -> Path:
    return Path(str(resources.files(__package__) / "presets" / f"{name}.toml"))


def load_line(name_or_path: str | Path) -> LineDefinition:
    """A preset by name (see `preset_names()`) or a line definition file by path."""
    text = str(name_or_path)
    if text in preset_names():
        return load_line_file(preset_path(text))
    path = Path(text)
    if not path.exists():
        raise LineDefinitionError(
            text, [f"no such file, and not a preset name (presets: {', '.join(preset_names())})"])
    return load_line_file(path)


def load_line_file(path: str | Path) -> LineDefinition:
    path = Path(path)
    return parse_line(_read_with_bases(path, ()), origin=str(path))


def _read_with_bases(path: Path, seen: tuple[str, ...]) -> dict:
    """The file's TOML data merged over the data of the line it `extends` (a preset name or a
    path relative to the file), recursively."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise LineDefinitionError(str(path), [f"not valid TOML: {exc}"]) from None
    except OSError as exc:
        raise LineDefinitionError(str(path), [f"cannot be read: {exc.strerror or exc}"]) from None
    line = data.get("line", {})
    base = line.pop("extends", None) if isinstance(line, dict) else None
    if base is None:
        return data
    if not isinstance(base, str):
        raise LineDefinitionError(str(path), [f"line.extends: expected a preset name or a file "
                                              f"path, got {base!r}"])
    if base in preset_names():
        base_path = preset_path(base)
    else:
        base_path = (path.parent / base)
        if not base_path.exists():
            raise LineDefinitionError(str(path), [
                f"line.extends: {base!r} is neither a preset ({', '.join(preset_names())}) nor "
                f"a file next to this one"])
    key = str(base_path.resolve())
    if key in seen:
        raise LineDefinitionError(str(path), [f"line.extends: {base!r} extends itself"])
    merged = _read_with_bases(base_path, seen + (key,))
    merged.setdefault("line", {})["name"] = line.get("name", path.stem)
    for section, value in data.items():
        if isinstance(value, dict) and isinstance(merged.get(section), dict):
            merged[section] = {**merged[section], **value}
        else:
            merged[section] = value
    return merged


_KNOWN = {
    "line": {"name", "description", "extends", "contact_wire_shape"},
    "spans": {"count", "length_m", "lengths_m", "encumbrance_m", "dropper_positions_m"},
    "contact_wire": {"mass_kg_per_m", "tension_N", "EA_N", "EI_Nm2", "height_m"},
    "messenger_wire": {"mass_kg_per_m", "tension_N", "EA_N", "EI_Nm2"},
    "dropper": {"mass_kg_per_m", "EA_N", "stiffness_N_per_m", "clamp_mass_messenger_kg",
                "clamp_mass_contact_wire_kg"},
    "steady_arm": {"mass_kg", "stiffness_N_per_m", "holds_contact_wire_height"},
    "messenger_support": {"stiffness_N_per_m", "claw_mass_kg"},
    "registration": {"contact_wire_mass_kg"},
    "stagger": {"contact_wire_m"},
    "presag": {"per_mille", "shape", "heights_at_droppers_mm"},
    "anchoring": {"left", "right"},
    "damping": {"rayleigh_alpha_per_s", "rayleigh_beta_s"},
    "sources": None,
}


class _Reader:
    """Reads typed values out of the parsed TOML, collecting every problem instead of raising."""

    def __init__(self, data: Mapping[str, Any]):
        self.data = data
        self.problems: list[str] = []

    def table(self, name: str) -> Mapping[str, Any]:
        value = self.data.get(name, {})
        if not isinstance(value, Mapping):
            self.problems.append(f"[{name}]: expected a table, got {type(value).__name__}")
            return {}
        return value

    def number(self, section: str, key: str, *, default: float | None = None, positive=False,
               nonnegative=False, required=True, allow_inf=False) -> float | None:
        tab = self.table(section)
        if key not in tab:
            if default is None and required:
                self.problems.append(f"{section}.{key}: missing (expected a number)")
            return default
        value = tab[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.problems.append(f"{section}.{key}: expected a number, got {value!r}")
            return default
        value = float(value)
        if math.isnan(value) or (math.isinf(value) and not allow_inf):
            self.problems.append(f"{section}.{key}: expected a finite number, got {value!r}")
            return default
        if positive and not value > 0:
            self.problems.append(f"{section}.{key}: expected a positive number, got {value!r}")
        if nonnegative and value < 0:
            self.problems.append(f"{section}.{key}: expected a number >= 0, got {value!r}")
        return value

    def number_list(self, section: str, key: str) -> list[float] | None:
        value = self.table(section).get(key)
        if value is None:
            return None
        if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            self.problems.append(f"{section}.{key}: expected a list of numbers, got {value!r}")
            return None
        return [float(v) for v in value]


def parse_line(data: Mapping[str, Any], origin: str = "<memory>") -> LineDefinition:
    """Validate parsed TOML data and build the `LineDefinition` (all problems reported at once)."""
    r = _Reader(data)
    p = r.problems
    for section, value in data.items():
        if section not in _KNOWN:
            p.append(f"[{section}]: unknown section (expected one of {', '.join(_KNOWN)})")
        elif _KNOWN[section] is not None and isinstance(value, Mapping):
            for key in value:
                if key not in _KNOWN[section]:
                    p.append(f"{section}.{key}: unknown key (expected one of "
                             f"{', '.join(sorted(_KNOWN[section]))})")

    name = str(r.table("line").get("name", Path(origin).stem))
    shape = r.table("line").get("contact_wire_shape", "sagging")
    description = str(r.table("line").get("description", ""))

    spans = _parse_spans(r)

    def wire(section: str) -> WireSpec:
        return WireSpec(
            mass_kg_per_m=r.number(section, "mass_kg_per_m", positive=True) or 1.0,
            tension_N=r.number(section, "tension_N", positive=True) or 1.0,
            EA_N=r.number(section, "EA_N", positive=True) or 1.0,
            EI_Nm2=r.number(section, "EI_Nm2", nonnegative=True, default=0.0) or 0.0,
        )

    contact_wire = wire("contact_wire")
    messenger_wire = wire("messenger_wire")
    height = r.number("contact_wire", "height_m", positive=True, default=5.3)

    ea = r.number("dropper", "EA_N", positive=True, required=False)
    k = r.number("dropper", "stiffness_N_per_m", positive=True, required=False)
    if (ea is None) == (k is None) and "dropper" in data:
        p.append("dropper: expected exactly one of EA_N or stiffness_N_per_m")
    if "dropper" not in data:
        p.append("[dropper]: missing (expected mass_kg_per_m and EA_N or stiffness_N_per_m)")
    dropper = DropperSpec(
        mass_kg_per_m=r.number("dropper", "mass_kg_per_m", nonnegative=True, default=0.0),
        EA_N=ea, stiffness_N_per_m=k,
        clamp_mass_messenger_kg=r.number("dropper", "clamp_mass_messenger_kg", nonnegative=True,
                                         default=0.0),
        clamp_mass_contact_wire_kg=r.number("dropper", "clamp_mass_contact_wire_kg",
                                            nonnegative=True, default=0.0),
    )

    ms_k = r.table("messenger_support").get("stiffness_N_per_m", "rigid")
    if ms_k == "rigid":
        ms_stiff = math.inf
    else:
        ms_stiff = r.number("messenger_support", "stiffness_N_per_m", positive=True) or math.inf
    supports = SupportSpec(
        steady_arm_mass_kg=r.number("steady_arm", "mass_kg", nonnegative=True, default=0.0),
        steady_arm_stiffness_N_per_m=r.number("steady_arm", "stiffness_N_per_m", nonnegative=True,
                                              default=0.0),
        messenger_support_stiffness_N_per_m=ms_stiff,
        messenger_claw_mass_kg=r.number("messenger_support", "claw_mass_kg", nonnegative=True,
                                        default=0.0),
        registration_mass_kg=r.number("registration", "contact_wire_mass_kg", nonnegative=True,
                                      default=0.0),
        steady_arm_holds_height=_boolean(r, "steady_arm", "holds_contact_wire_height", True),
    )
    stagger = r.number("stagger", "contact_wire_m", nonnegative=True, default=0.0)
    presag = _parse_presag(r, spans[2] if spans else None)
    damping = DampingSpec(
        alpha_per_s=r.number("damping", "rayleigh_alpha_per_s", nonnegative=True, default=0.0),
        beta_s=r.number("damping", "rayleigh_beta_s", nonnegative=True, default=0.0))
    left, right = _parse_anchor(r, "left"), _parse_anchor(r, "right")
    if left.horizontal == "tensioned" and right.horizontal == "tensioned":
        p.append("anchoring: at least one end must be horizontally 'fixed' (a line tensioned at "
                 "both ends needs a mid-point anchor, which this model does not have)")

    sources = data.get("sources", {})
    if not isinstance(sources, Mapping):
        p.append("[sources]: expected a table of \"section.key\" = \"status: source\"")
        sources = {}
    else:
        for key, text in sources.items():
            if not isinstance(text, str) or text.split(":", 1)[0].strip() not in STATUSES:
                p.append(f"sources.\"{key}\": expected \"STATUS: where from\" with STATUS one of "
                         f"{', '.join(STATUSES)}, got {text!r}")

    if p:
        raise LineDefinitionError(origin, p)
    lengths, enc, drops = spans
    line = LineDefinition(
        name=name, description=description, span_lengths_m=tuple(lengths),
        encumbrance_m=tuple(enc), dropper_positions_m=tuple(tuple(x) for x in drops),
        contact_wire=contact_wire, messenger_wire=messenger_wire, dropper=dropper,
        supports=supports, contact_wire_height_m=height, stagger_m=stagger, presag=presag,
        anchor_left=left, anchor_right=right, damping=damping, contact_wire_shape=shape,
        sources=dict(sources), origin=origin)
    return _revalidate(line, origin)


def _parse_spans(r: _Reader):
    p = r.problems
    tab = r.table("spans")
    if "spans" not in r.data:
        p.append("[spans]: missing (expected count, length_m or lengths_m, encumbrance_m, "
                 "dropper_positions_m)")
        return None
    lengths = r.number_list("spans", "lengths_m")
    if lengths is None:
        count = tab.get("count")
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            p.append(f"spans.count: expected a whole number >= 1, got {count!r}")
            return None
        length = r.number("spans", "length_m", positive=True)
        if length is None:
            return None
        lengths = [length] * count
    elif "count" in tab and tab["count"] != len(lengths):
        p.append(f"spans.count: {tab['count']!r} does not match the {len(lengths)} lengths_m")
    if any(not (x > 0) for x in lengths):
        p.append(f"spans.lengths_m: expected positive lengths, got {lengths}")
    n = len(lengths)
    enc_raw = tab.get("encumbrance_m")
    if isinstance(enc_raw, list):
        enc = r.number_list("spans", "encumbrance_m") or []
        if len(enc) != n + 1:
            p.append(f"spans.encumbrance_m: expected one value per support ({n + 1}), "
                     f"got {len(enc)}")
    else:
        e = r.number("spans", "encumbrance_m", positive=True)
        enc = [e or 1.0] * (n + 1)
    if any(not (e > 0) for e in enc):
        p.append(f"spans.encumbrance_m: expected positive values, got {enc}")
    raw = tab.get("dropper_positions_m")
    if raw is None:
        p.append("spans.dropper_positions_m: missing (expected a list of positions from the span "
                 "start, or one list per span)")
        return None
    if isinstance(raw, list) and raw and all(isinstance(v, list) for v in raw):
        if len(raw) != n:
            p.append(f"spans.dropper_positions_m: expected one list per span ({n}), got {len(raw)}")
            return None
        drops = raw
    elif isinstance(raw, list):
        drops = [raw] * n
    else:
        p.append(f"spans.dropper_positions_m: expected a list of numbers, got {raw!r}")
        return None
    out = []
    for i, (length, pos) in enumerate(zip(lengths, drops)):
        if not pos or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos):
            p.append(f"spans.dropper_positions_m (span {i + 1}): expected a non-empty list of "
                     f"numbers, got {pos!r}")
            out.append([])
            continue
        pos = [float(v) for v in pos]
        if any(not (0.0 < v < length) for v in pos):
            p.append(f"spans.dropper_positions_m (span {i + 1}): every dropper must lie strictly "
                     f"inside its span (0, {length:g}) m, got {pos}")
        if any(b <= a for a, b in zip(pos, pos[1:])):
            p.append(f"spans.dropper_positions_m (span {i + 1}): expected strictly increasing "
                     f"positions, got {pos}")
        out.append(pos)
    return lengths, enc, out


def _boolean(r: _Reader, section: str, key: str, default: bool) -> bool:
    value = r.table(section).get(key, default)
    if not isinstance(value, bool):
        r.problems.append(f"{section}.{key}: expected true or false, got {value!r}")
        return default
    return value


def _parse_presag(r: _Reader, drops) -> PresagSpec:
    tab = r.table("presag")
    heights = r.number_list("presag", "heights_at_droppers_mm")
    shape = tab.get("shape", "supports")
    if shape not in PRESAG_SHAPES:
        r.problems.append(f"presag.shape: expected one of {', '.join(PRESAG_SHAPES)}, got {shape!r}")
        shape = "supports"
    if heights is not None:
        if "per_mille" in tab:
            r.problems.append("presag: give per_mille or heights_at_droppers_mm, not both")
        if drops and any(len(d) != len(heights) for d in drops):
            r.problems.append(f"presag.heights_at_droppers_mm: expected one value per dropper of "
                              f"every span, got {len(heights)}")
        return PresagSpec(per_mille=None, shape=shape,
                          heights_at_droppers_m=tuple(h * 1e-3 for h in heights))
    per_mille = r.number("presag", "per_mille", default=0.0)
    return PresagSpec(per_mille=per_mille, shape=shape)


def _parse_anchor(r: _Reader, side: str) -> AnchorSpec:
    tab = r.table("anchoring").get(side, {})
    default = AnchorSpec(horizontal="fixed" if side == "left" else "tensioned")
    if not isinstance(tab, Mapping):
        r.problems.append(f"anchoring.{side}: expected a table {{ horizontal = ..., vertical = ... }}")
        return default
    h = tab.get("horizontal", default.horizontal)
    v = tab.get("vertical", default.vertical)
    for key, value, allowed in (("horizontal", h, ("fixed", "tensioned")),
                                ("vertical", v, ("fixed", "support"))):
        if value not in allowed:
            r.problems.append(f"anchoring.{side}.{key}: expected one of {', '.join(allowed)}, "
                              f"got {value!r}")
    for key in tab:
        if key not in ("horizontal", "vertical"):
            r.problems.append(f"anchoring.{side}.{key}: unknown key (expected horizontal, vertical)")
    return AnchorSpec(horizontal=h, vertical=v)


def _revalidate(line: LineDefinition, origin: str) -> LineDefinition:
    """Cross-field checks that also apply to programmatic variants."""
    p = []
    if line.presag.per_mille is not None:
        if not math.isfinite(line.presag.per_mille) or abs(line.presag.per_mille) > 5.0:
            p.append(f"presag.per_mille: expected a value between -5 and 5 per mille, got "
                     f"{line.presag.per_mille!r}")
    for name, wire in (("contact_wire", line.contact_wire), ("messenger_wire", line.messenger_wire)):
        if not (math.isfinite(wire.tension_N) and wire.tension_N > 0):
            p.append(f"{name}.tension_N: expected a positive number, got {wire.tension_N!r}")
        elif wire.tension_N / wire.EA_N > 0.01:
            p.append(f"{name}.tension_N: {wire.tension_N:g} N strains the wire by more than 1 % "
                     f"(EA_N = {wire.EA_N:g}); check the units")
    if min(line.encumbrance_m) <= 0:
        p.append("spans.encumbrance_m: expected positive values")
    if line.contact_wire_shape not in CONTACT_WIRE_SHAPES:
        p.append(f"line.contact_wire_shape: expected one of {', '.join(map(repr, CONTACT_WIRE_SHAPES))} "
                 f"(the contact wire between droppers), got {line.contact_wire_shape!r}")
    if p:
        raise LineDefinitionError(origin, p)
    return line
