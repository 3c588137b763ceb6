"""The seed study's findings judged under the measures fixed in references/seed_measures.toml
(issue 13): each finding holds, differs or is undecided, from the per-span contact-force stds
with their paired span-to-span scatter.

Input: `Tables` per tension class: the grid's speeds and pre-sags, `span_std[i, j, k]` (the std
in evaluated span k at speed i and pre-sag j, the same spans for every run) and `std[i, j]` (the
whole section's). `judge(tables, measures)` -> one verdict per finding of the file;
`earliest(tables)` -> the first measures (commit 7e22e13) on the 4-point pre-sag subset, for the
side-by-side report. The rules are described in the measures file itself.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

MEASURES = Path(__file__).resolve().parent / "references" / "seed_measures.toml"
HOLDS, DIFFERS, UNDECIDED = "holds", "differs", "undecided"


class MeasuresError(ValueError):
    """Tables that the measures cannot judge (a speed or pre-sag missing, too few spans)."""


@dataclass(frozen=True)
class Tables:
    speeds: tuple[float, ...]
    presags: tuple[float, ...]
    span_std: np.ndarray  # (speeds, presags, spans) [N]
    std: np.ndarray  # (speeds, presags) [N]

    def __post_init__(self):
        n_v, n_p = len(self.speeds), len(self.presags)
        if self.span_std.ndim != 3 or self.span_std.shape[:2] != (n_v, n_p):
            raise MeasuresError(f"span_std: expected shape ({n_v}, {n_p}, spans), got "
                                f"{self.span_std.shape}")
        if self.span_std.shape[2] < 2:
            raise MeasuresError("span_std: a paired scatter needs at least 2 evaluated spans")
        if self.std.shape != (n_v, n_p):
            raise MeasuresError(f"std: expected shape ({n_v}, {n_p}), got {self.std.shape}")

    def i(self, speed: float) -> int:
        return _index(self.speeds, speed, "speed")

    def j(self, presag: float) -> int:
        return _index(self.presags, presag, "pre-sag")


def _index(values, x, what) -> int:
    for k, v in enumerate(values):
        if abs(v - x) < 1e-9:
            return k
    raise MeasuresError(f"the tables have no {what} {x:g} (have {', '.join(f'{v:g}' for v in values)})")


def load_measures(path: Path = MEASURES) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def speeds_in(band: str, speeds) -> list[float]:
    """The grid speeds a band of the measures file names: "below V", "above V", "up to V",
    "at V" (km/h; below / above strict, as the paper's "lower than", "above", "faster than")."""
    kind, _, value = band.rpartition(" ")
    v = float(value)
    pick = {"below": lambda s: s < v - 1e-9, "above": lambda s: s > v + 1e-9,
            "up to": lambda s: s <= v + 1e-9, "at": lambda s: abs(s - v) <= 1e-9}.get(kind)
    if pick is None:
        raise MeasuresError(f"speed band {band!r}: expected 'below V', 'above V', 'up to V' or "
                            f"'at V'")
    return [s for s in speeds if pick(s)]


def paired(t: Tables, speed: float, p: float, q: float, confidence: float = 0.95):
    """(D, h): mean over the evaluated spans of s_k(p) - s_k(q) at one speed and the half-width
    of its confidence interval (Student t over the spans)."""
    d = t.span_std[t.i(speed), t.j(p)] - t.span_std[t.i(speed), t.j(q)]
    n = d.size
    h = stats.t.ppf(0.5 + confidence / 2, n - 1) * float(np.std(d, ddof=1)) / math.sqrt(n)
    return float(np.mean(d)), float(h)


def _combine(parts: list[str]) -> str:
    """One verdict of several that must all hold: differs if any differs, holds if all hold."""
    if DIFFERS in parts:
        return DIFFERS
    return HOLDS if parts and all(p == HOLDS for p in parts) else UNDECIDED


class _Judge:
    def __init__(self, tables: dict[str, Tables], measures: dict):
        self.t, self.m = tables, measures
        th = measures["thresholds"]
        self.lo, self.hi = float(th["insensitive_below"]), float(th["sensitive_above"])
        self.conf = float(measures["grid"].get("confidence", 0.95))

    def effects(self, c, v):
        """Per pre-sag other than 0: (relative effect, lower bound, upper bound) at speed v."""
        t = self.t[c]
        s0 = float(t.std[t.i(v), t.j(0.0)])
        out = {}
        for p in t.presags:
            if p == 0.0:
                continue
            D, h = paired(t, v, p, 0.0, self.conf)
            out[p] = (D / s0, max(abs(D) - h, 0.0) / s0, (abs(D) + h) / s0)
        return out

    def insensitive(self, c, v):
        e = self.effects(c, v)
        if all(up < self.lo for _, _, up in e.values()):
            return HOLDS, e
        if any(low > self.lo for _, low, _ in e.values()):
            return DIFFERS, e
        return UNDECIDED, e

    def sensitive(self, c, v):
        e = self.effects(c, v)
        if any(low > self.hi for _, low, _ in e.values()):
            return HOLDS, e
        if all(up < self.hi for _, _, up in e.values()):
            return DIFFERS, e
        return UNDECIDED, e

    def lower(self, c, v, p, q):
        """p lower than q at v: holds / differs (established higher) / undecided."""
        D, h = paired(self.t[c], v, p, q, self.conf)
        return (HOLDS if D + h < 0 else DIFFERS if D - h > 0 else UNDECIDED), (D, h)


def _fmt_effects(e: dict) -> str:
    big = max(e.items(), key=lambda kv: abs(kv[1][0]))
    return f"largest {big[0]:g}: {100 * big[1][0]:+.1f} % [{100 * big[1][1]:.1f}, {100 * big[1][2]:.1f}]"


def judge(tables: dict[str, Tables], measures: dict | None = None) -> list[dict]:
    """Every finding of the measures file whose classes are in `tables`: its verdict, the
    numbers it rests on (per speed), the paper's words."""
    measures = measures or load_measures()
    J = _Judge(tables, measures)
    th = measures["thresholds"]
    out = []
    for f in measures["finding"]:
        rule, cls = f["rule"], f["class"]
        classes = (list(tables) if cls == "each" else ["low", "base", "high"] if cls == "all"
                   else [cls])
        if any(c not in tables for c in classes) or not classes:
            continue
        per = []
        if rule in ("insensitive", "sensitive", "slight-lower", "large-higher", "order",
                    "no-presag"):
            c = classes[0]
            t = tables[c]
            speeds = speeds_in(f["speeds"], t.speeds)
            for v in speeds:
                if rule in ("insensitive", "sensitive"):
                    verdict, e = getattr(J, rule)(c, v)
                    per.append((v, verdict, _fmt_effects(e)))
                elif rule == "slight-lower":
                    slight = [p for p in th["slight_presags_per_mille"] if p in t.presags]
                    best = min(slight, key=lambda p: t.std[t.i(v), t.j(p)])
                    verdict, (D, h) = J.lower(c, v, best, 0.0)
                    per.append((v, verdict, f"{best:g} vs 0: {D:+.2f} +- {h:.2f} N"))
                elif rule == "large-higher":
                    parts, texts = [], []
                    for p in th["large_presags_per_mille"]:
                        if p not in t.presags:
                            continue
                        verdict, (D, h) = J.lower(c, v, 0.0, p)
                        parts.append(verdict)
                        texts.append(f"{p:g}: {-D:+.2f}+-{h:.2f}")
                    per.append((v, _combine(parts), "vs 0 [N]: " + ", ".join(texts)))
                elif rule == "order":
                    ps = [float(p) for p in f["presags_per_mille"]]
                    parts, texts = [], []
                    for a, b in zip(ps[:-1], ps[1:]):
                        verdict, (D, h) = J.lower(c, v, a, b)
                        parts.append(verdict)
                        texts.append(f"{a:g} - {b:g}: {D:+.2f} +- {h:.2f} N")
                    per.append((v, _combine(parts), "; ".join(texts)))
                else:  # no-presag
                    i = t.i(v)
                    best = t.presags[int(np.argmin(t.std[i]))]
                    verdict0, (D, h) = J.lower(c, v, best, 0.0)  # 0 established higher?
                    if verdict0 == HOLDS:
                        verdict = DIFFERS
                    elif best <= float(th["no_presag_per_mille"]) + 1e-9:
                        verdict = HOLDS
                    else:
                        verdict = UNDECIDED
                    per.append((v, verdict, f"optimum {best:g}, 0 vs it {-D:+.2f} +- {h:.2f} N"))
            verdict = _combine([p[1] for p in per]) if per else UNDECIDED
        elif rule == "tension-order":
            p = float(f["presags_per_mille"][0])
            speeds = speeds_in(f["speeds"], tables["base"].speeds)
            mean = {}
            for c in classes:
                t = tables[c]
                rel, hw = [], []
                for v in speeds:
                    D, h = paired(t, v, p, 0.0, J.conf)
                    s0 = float(t.std[t.i(v), t.j(0.0)])
                    rel.append(abs(D) / s0)
                    hw.append(h / s0)
                mean[c] = (float(np.mean(rel)), float(np.sqrt(np.sum(np.square(hw)))) / len(hw))
            parts = []
            for a, b in (("low", "base"), ("base", "high")):
                d = mean[a][0] - mean[b][0]
                h = math.hypot(mean[a][1], mean[b][1])
                parts.append(HOLDS if d - h > 0 else DIFFERS if d + h < 0 else UNDECIDED)
            verdict = _combine(parts)
            per = [(c, "", f"{100 * mean[c][0]:.1f} % +- {100 * mean[c][1]:.1f}") for c in classes]
        elif rule == "optimum-trend":
            for c in classes:
                t = tables[c]
                opt = {v: optimum(t, v, J.conf) for v in t.speeds}
                lo_v = speeds_in(f["low_speeds"][c], t.speeds)
                hi_v = speeds_in(f["high_speeds"][c], t.speeds)
                if not lo_v or not hi_v:
                    continue
                d = (np.mean([opt[v][0] for v in lo_v]) - np.mean([opt[v][0] for v in hi_v]))
                hw = np.mean([(opt[v][2] - opt[v][1]) / 2 for v in lo_v + hi_v])
                verdict_c = HOLDS if d > hw else DIFFERS if d < -hw else UNDECIDED
                per.append((c, verdict_c, f"mean optimum low speeds - high speeds {d:+.2f} per "
                                          f"mille, mean band half-width {hw:.2f}"))
            verdict = _combine([p[1] for p in per]) if per else UNDECIDED
        else:
            raise MeasuresError(f"finding {f['id']}: unknown rule {rule!r}")
        out.append({"id": f["id"], "finding": f["seed"], "paper": f["paper"], "rule": rule,
                    "verdict": verdict,
                    "per": [{"at": a, "verdict": b, "numbers": n} for a, b, n in per]})
    return out


def optimum(t: Tables, speed: float, confidence: float = 0.95) -> tuple[float, float, float]:
    """(p*, lowest, highest pre-sag of the band of grid pre-sags not established worse than p*
    (paired)) at one speed: the optimum of Fig. 9 with its band."""
    best = t.presags[int(np.argmin(t.std[t.i(speed)]))]
    band = []
    for p in t.presags:
        D, h = paired(t, speed, best, p, confidence)
        if p == best or not D + h < 0:  # best not established lower than p
            band.append(p)
    return best, min(band), max(band)


def earliest(tables: dict[str, Tables], presags=(0.0, 0.2, 0.5, 1.0)) -> list[dict]:
    """The first measures (7e22e13) on the pre-sag subset: relative spread (max - min) / mean
    over `presags` at the highest speed <= 220 km/h and at the highest speed; the optimum of the
    subset at the first against the last speed. Booleans, as they were."""
    out = []

    def spread(c, v):
        t = tables[c]
        row = np.array([t.std[t.i(v), t.j(p)] for p in presags])
        return float((row.max() - row.min()) / row.mean())

    any_t = next(iter(tables.values()))
    lo_v = max(v for v in any_t.speeds if v <= 220.0)
    hi_v = max(any_t.speeds)
    if "base" in tables:
        a, b = spread("base", lo_v), spread("base", hi_v)
        out.append({"id": "base-insensitive-low-speed", "holds": a < b,
                    "numbers": f"relative spread {lo_v:g}: {a:.2f}, {hi_v:g}: {b:.2f}"})
        t = tables["base"]
        r = {p: float(t.std[t.i(hi_v), t.j(p)]) for p in presags}
        out.append({"id": "base-slight-helps", "holds": r[0.2] < r[0.0] < r[max(presags)],
                    "numbers": ", ".join(f"{p:g}: {x:.2f}" for p, x in r.items())})
    if all(c in tables for c in ("low", "base", "high")):
        s = {c: spread(c, hi_v) for c in ("low", "base", "high")}
        out.append({"id": "tension-lowers-sensitivity",
                    "holds": s["low"] > s["base"] > s["high"],
                    "numbers": ", ".join(f"{c} {x:.2f}" for c, x in s.items())})
    for c, t in tables.items():
        sub = [t.j(p) for p in presags]
        best = [presags[int(np.argmin(t.std[i, sub]))] for i in range(len(t.speeds))]
        out.append({"id": f"optimum-falls-with-speed ({c})",
                    "holds": bool(best[0] > best[-1] and (c != "high" or best[-1] < 0.05)),
                    "numbers": ", ".join(f"{v:g}: {p:g}" for v, p in zip(t.speeds, best))})
    return out
