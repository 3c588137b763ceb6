"""From a line definition to a meshed catenary, and its form-finding problem.

`build_catenary(line, MeshOptions())` places nodes at every support and dropper and subdivides
between them (element length at most `element_length_m`); the contact wire and the messenger share
the node positions along x, so each dropper joins two nodes of the same x. Node numbering is
interleaved (contact-wire node 2i, messenger node 2i+1) to keep the matrices banded.

What holds the wires (seed Eq. 6: steady arms `sa`, messenger supports/claws `ms`):
- inner supports: steady arm on the contact wire (vertical spring + mass) and the messenger
  support (vertical spring, or rigid); registration and claw masses;
- ends: `vertical = "fixed"` pins both wires vertically, `"support"` treats the end like an inner
  support; `horizontal = "fixed"` pins x, `"tensioned"` applies the design tension (balance weight);
- in 3D, every support holds both wires laterally at the stagger (registration is a strut).

`CatenaryModel.form_finding_problem()` states which coordinates the design prescribes and what
balances each (see formfinding.py); `initial_guess()` starts Newton from the taut-string solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .formfinding import FormFindingProblem
from .line import LineDefinition
from .structure import DropperSet, Springs, Structure, Wire

CW, MW = 0, 1


@dataclass(frozen=True)
class MeshOptions:
    """Discretisation, not physics: element length and dimension (2 = vertical plane x-z, 3 = with
    lateral y and stagger)."""

    element_length_m: float = 1.0
    dim: int = 2

    def __post_init__(self):
        if not (self.element_length_m > 0 and math.isfinite(self.element_length_m)):
            raise ValueError(f"element_length_m: expected a positive length, got "
                             f"{self.element_length_m!r}")
        if self.dim not in (2, 3):
            raise ValueError(f"dim: expected 2 or 3, got {self.dim!r}")


@dataclass(frozen=True)
class CatenaryModel:
    line: LineDefinition
    options: MeshOptions
    structure: Structure
    x: np.ndarray  # node x along the line (grid points), shared by both wires
    support_index: np.ndarray  # grid index of every support (spans + 1)
    dropper_index: np.ndarray  # grid index of every dropper, in order along the line
    dropper_span: np.ndarray  # span (0-based) of every dropper
    tension_end: str  # where form-finding applies the tension ("left" | "right")

    # --- nodes ---------------------------------------------------------------------------------
    @property
    def n_grid(self) -> int:
        return self.x.size

    def node(self, wire: int, grid) -> np.ndarray:
        return 2 * np.asarray(grid) + wire

    def dof(self, wire: int, grid, comp: int) -> np.ndarray:
        return self.structure.pos_dof(self.node(wire, grid), comp)

    @property
    def z(self) -> int:
        return self.structure.vertical

    def support_design(self):
        """Per support: contact-wire height, messenger height, lateral position (stagger)."""
        line = self.line
        h = line.contact_wire_height_m
        zc = np.full(self.support_index.size, h)
        zm = h + np.asarray(line.encumbrance_m)
        y = np.array([line.stagger_m * (1 if k % 2 == 0 else -1)
                      for k in range(self.support_index.size)])
        return zc, zm, y

    def dropper_targets(self) -> np.ndarray:
        """Designed absolute contact-wire height at every dropper (pre-sag profile)."""
        flat = [t for span in self.line.presag_targets_m() for t in span]
        return self.line.contact_wire_height_m + np.asarray(flat)

    # --- form-finding set-up -------------------------------------------------------------------
    def form_finding_problem(self) -> FormFindingProblem:
        s, d, z = self.structure, self.structure.dim, self.z
        grid = np.arange(self.n_grid)
        zc, zm, y = self.support_design()
        q, L0 = self.initial_guess()
        held = self.support_index
        if not self.line.supports.steady_arm_holds_height:
            # only anchored ends hold the contact wire at its design height
            held = self.support_index[np.isin(self.dof(CW, self.support_index, z), s.fixed_dofs)]
        prescribed = [self.dof(CW, grid, 0), self.dof(MW, grid, 0),
                      self.dof(CW, self.dropper_index, z),
                      self.dof(CW, held, z), self.dof(MW, self.support_index, z)]
        forces = [self.dof(CW, held, z), self.dof(MW, self.support_index, z)]
        if d == 3:
            lateral = [self.dof(CW, self.support_index, 1), self.dof(MW, self.support_index, 1)]
            prescribed += lateral
            forces += lateral
        fixed_end = 0 if self.tension_end == "right" else self.n_grid - 1
        forces += [self.dof(CW, [fixed_end], 0), self.dof(MW, [fixed_end], 0)]
        return FormFindingProblem(structure=s, q0=q, L0=L0,
                                  prescribed=np.concatenate(prescribed),
                                  force_dofs=np.concatenate(forces))

    def initial_guess(self):
        """Coordinates and lengths of the taut-string solution: contact wire on its targets,
        messenger from the string equation H z'' = -loads with the droppers carrying the
        contact-wire weight of their share of the span."""
        line, s, d, z = self.line, self.structure, self.structure.dim, self.z
        q = np.zeros(s.n_dofs)
        zc_s, zm_s, y_s = self.support_design()
        xs = self.x[self.support_index]
        # contact wire: linear through supports and dropper targets
        key = np.concatenate([self.support_index, self.dropper_index])
        order = np.argsort(self.x[key])
        key_x = self.x[key][order]
        key_z = np.concatenate([zc_s, self.dropper_targets()])[order]
        zc = np.interp(self.x, key_x, key_z)
        # messenger: per span, a string with the dropper loads and its own weight
        g = s.gravity
        cw, mw, dr = line.contact_wire, line.messenger_wire, line.dropper
        xd = self.x[self.dropper_index]
        fd = np.zeros(xd.size)
        for k in range(xs.size - 1):
            idx = np.nonzero(self.dropper_span == k)[0]
            pts = np.concatenate([[xs[k]], xd[idx], [xs[k + 1]]])
            trib = 0.5 * (pts[2:] - pts[:-2])
            fd[idx] = g * (cw.mass_kg_per_m * trib + dr.clamp_mass_contact_wire_kg
                           + dr.clamp_mass_messenger_kg)
        zm = np.interp(self.x, xs, zm_s)
        for k in range(xs.size - 1):
            a, b = xs[k], xs[k + 1]
            span = b - a
            inside = (self.x >= a) & (self.x <= b)
            xx = self.x[inside] - a
            moment = 0.5 * g * mw.mass_kg_per_m * xx * (span - xx)
            for j in np.nonzero(self.dropper_span == k)[0]:
                p = xd[j] - a
                moment += fd[j] * np.where(xx <= p, xx * (span - p), p * (span - xx)) / span
            zm[inside] -= moment / mw.tension_N
        ys = np.interp(self.x, xs, y_s)
        for wire, zz, spec in ((CW, zc, cw), (MW, zm, mw)):
            nodes = self.node(wire, np.arange(self.n_grid))
            q[s.pos_dof(nodes, 0)] = self.x
            q[s.pos_dof(nodes, z)] = zz
            if d == 3:
                q[s.pos_dof(nodes, 1)] = ys
            pos = np.stack([self.x, ys, zz], axis=1) if d == 3 else np.stack([self.x, zz], axis=1)
            tang = np.gradient(pos, self.x, axis=0)
            tang /= np.linalg.norm(tang, axis=1)[:, None]
            stretch = 1.0 + spec.tension_N / spec.EA_N
            for k in range(d):
                q[s.slope_dof(nodes, k)] = stretch * tang[:, k]
        L0 = np.zeros(s.n_lengths)
        sl = s.length_slices()
        for w, spec in zip(s.wires, (cw, mw)):
            r = q[s.pos_dof(w.nodes[:, None], np.arange(d))]
            chord = np.linalg.norm(np.diff(r, axis=0), axis=1)
            L0[sl[w.name]] = chord / (1.0 + spec.tension_N / spec.EA_N)
        length = zm[self.dropper_index] - zc[self.dropper_index]
        k_d = dr.EA_N / length if dr.EA_N else dr.stiffness_N_per_m
        L0[sl["droppers"]] = length - fd / k_d
        return q, L0

    # --- after form-finding --------------------------------------------------------------------
    def with_support_forces(self, q: np.ndarray, force_dofs: np.ndarray,
                            forces: np.ndarray) -> "CatenaryModel":
        """The model whose support springs carry the found preloads (their rest positions moved so
        that they push with the found force at the found position)."""
        s = self.structure
        rest = s.springs.rest.copy()
        lookup = dict(zip(force_dofs.tolist(), forces.tolist()))
        for i, dof in enumerate(s.springs.dof):
            f = lookup.get(int(dof), 0.0)
            k = s.springs.stiffness[i]
            rest[i] = q[dof] + (f / k if k > 0 else 0.0)
        # zero-stiffness supports (a steady arm without vertical stiffness) keep a constant force
        applied = s.applied.copy()
        for i, dof in enumerate(s.springs.dof):
            if s.springs.stiffness[i] == 0:
                applied[dof] += lookup.get(int(dof), 0.0)
        fixed = s.fixed_dofs
        if self.tension_end_fixed():
            end = self.n_grid - 1 if self.tension_end == "right" else 0
            ends = np.array([self.dof(CW, end, 0), self.dof(MW, end, 0)])
            fixed = np.union1d(fixed, ends)
            applied[ends] = 0.0
        structure = replace(s, springs=Springs(dof=s.springs.dof, stiffness=s.springs.stiffness,
                                               rest=rest), applied=applied, fixed_dofs=fixed)
        return replace(self, structure=structure)

    def tension_end_fixed(self) -> bool:
        """True when neither end is tensioned: form-finding pulls one end with the design tension,
        and the analysis then holds it where it ended."""
        return (self.line.anchor_left.horizontal == "fixed"
                and self.line.anchor_right.horizontal == "fixed")


def build_catenary(line: LineDefinition, options: MeshOptions = MeshOptions()) -> CatenaryModel:
    xs = np.asarray(line.support_x_m)
    drops = line.dropper_x_m()
    xd = np.array([x for span in drops for x in span])
    dspan = np.array([k for k, span in enumerate(drops) for _ in span])
    key = np.concatenate([xs, xd])
    order = np.argsort(key, kind="stable")
    key = key[order]
    pieces = [key[:1]]
    for a, b in zip(key[:-1], key[1:]):
        n = max(1, math.ceil((b - a) / options.element_length_m - 1e-9))
        pieces.append(a + (b - a) * np.arange(1, n + 1) / n)
    x = np.concatenate(pieces)
    x[np.searchsorted(x, key - 1e-9)] = key  # exact key positions
    support_index = np.searchsorted(x, xs - 1e-9)
    dropper_index = np.searchsorted(x, xd - 1e-9)
    n = x.size
    d = options.dim
    ndpn = 2 * d
    z = d - 1
    cw, mw, dr, su = line.contact_wire, line.messenger_wire, line.dropper, line.supports
    carried = None
    if line.contact_wire_shape == "straight":
        # each contact-wire element's weight at the dropper or support on either side of it, by
        # the lever rule at its midpoint: no weight between them, so the wire is straight there
        held = np.unique(np.concatenate([support_index, dropper_index]))
        mid = 0.5 * (x[:-1] + x[1:])
        k = np.clip(np.searchsorted(x[held], mid) - 1, 0, held.size - 2)
        a, b = held[k], held[k + 1]
        carried = (2 * a, 2 * b, (x[b] - mid) / (x[b] - x[a]))
    wires = (Wire("contact_wire", 2 * np.arange(n), cw.EA_N, cw.EI_Nm2, cw.mass_kg_per_m,
                  weight_carried_at=carried),
             Wire("messenger_wire", 2 * np.arange(n) + 1, mw.EA_N, mw.EI_Nm2, mw.mass_kg_per_m))
    droppers = DropperSet(top=2 * dropper_index + 1, bottom=2 * dropper_index, EA=dr.EA_N,
                          stiffness=dr.stiffness_N_per_m, mass_per_m=dr.mass_kg_per_m,
                          clamp_mass_top=dr.clamp_mass_messenger_kg,
                          clamp_mass_bottom=dr.clamp_mass_contact_wire_kg)

    def pdof(node, comp):
        return int(node) * ndpn + comp

    zc_design = line.contact_wire_height_m
    spring_dof, spring_k, spring_rest, fixed = [], [], [], []
    mass_nodes, masses = [], []
    last = len(support_index) - 1
    for k, g in enumerate(support_index):
        cnode, mnode = 2 * g, 2 * g + 1
        end_anchor = (k == 0 and line.anchor_left.vertical == "fixed") or (
            k == last and line.anchor_right.vertical == "fixed")
        if end_anchor:
            fixed += [pdof(cnode, z), pdof(mnode, z)]
        else:
            spring_dof.append(pdof(cnode, z))
            spring_k.append(su.steady_arm_stiffness_N_per_m)
            spring_rest.append(zc_design)
            if math.isinf(su.messenger_support_stiffness_N_per_m):
                fixed.append(pdof(mnode, z))
            else:
                spring_dof.append(pdof(mnode, z))
                spring_k.append(su.messenger_support_stiffness_N_per_m)
                spring_rest.append(zc_design + line.encumbrance_m[k])
            mass_nodes += [cnode, mnode]
            masses += [su.steady_arm_mass_kg + su.registration_mass_kg, su.messenger_claw_mass_kg]
        if d == 3:
            fixed += [pdof(cnode, 1), pdof(mnode, 1)]
    applied = np.zeros(2 * n * ndpn)
    left_t = line.anchor_left.horizontal == "tensioned"
    right_t = line.anchor_right.horizontal == "tensioned"
    tension_end = "left" if left_t and not right_t else "right"
    if not left_t:
        fixed += [pdof(0, 0), pdof(1, 0)]
    if not right_t and tension_end != "right":
        fixed += [pdof(2 * (n - 1), 0), pdof(2 * (n - 1) + 1, 0)]
    # the design tension pulls the tensioned end outwards along the plan chord of its span
    stagger = line.stagger_m
    for wire_node_offset, spec in ((0, cw), (1, mw)):
        if tension_end == "right":
            node, span, sign = 2 * (n - 1) + wire_node_offset, line.span_lengths_m[-1], 1.0
        else:
            node, span, sign = wire_node_offset, line.span_lengths_m[0], -1.0
        cos_a = span / math.hypot(span, 2 * stagger) if d == 3 else 1.0
        applied[pdof(node, 0)] = sign * spec.tension_N * cos_a
    labels = {}
    for i in range(n):
        labels[2 * i] = f"contact wire at x = {x[i]:.3f} m"
        labels[2 * i + 1] = f"messenger wire at x = {x[i]:.3f} m"
    structure = Structure(
        dim=d, n_nodes=2 * n, wires=wires, droppers=droppers,
        springs=Springs(dof=np.array(spring_dof, int), stiffness=np.array(spring_k, float),
                        rest=np.array(spring_rest, float)),
        mass_nodes=np.array(mass_nodes, int), masses=np.array(masses, float),
        fixed_dofs=np.unique(np.array(fixed, int)), applied=applied, dof_labels=labels)
    return CatenaryModel(line=line, options=options, structure=structure, x=x,
                         support_index=support_index, dropper_index=dropper_index,
                         dropper_span=dspan, tension_end=tension_end)
