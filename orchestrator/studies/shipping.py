"""A sweep point as data, for workers that share no files with the client (dask.distributed on
machines of their own): the scenario with the point's overrides applied, the line definition
files it reads (the file and every file it `extends`) as bytes, and the FMUs it opens named by
their content (`FmuSet`, sent once per worker by `cluster.FmuFiles`). A worker makes the
scenario again from that alone (`unpack`), with the client's paths nowhere in it.

Call order: client `fmus = FmuSet()`, `ship_point(base, overrides, fmus) -> ShippedRun` for
every point (vendor FMUs join `fmus`), `fmus.add_ours(paths)`; worker `unpack(shipped, store,
scratch) -> Scenario` with `store` the folder the FMUs were written into (`FmuSet.write`).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..scenario import Scenario, apply_overrides, checked_scenario, read_scenario_data

REF_DIGITS = 16  # hex digits of an FMU's SHA-256 in its name on a worker (64 bits)


@dataclass(frozen=True)
class ShippedRun:
    """One run as data: no path in it is the client's."""

    origin: str  # the base scenario's path on the client, for messages only
    overrides: tuple[str, ...]
    scenario: Mapping[str, Any]  # overrides applied; line.file and pantograph fmus rewritten
    line_files: Mapping[str, bytes] = field(default_factory=dict)  # name in the bundle -> bytes
    vendor_fmus: Mapping[int, str] = field(default_factory=dict)  # pantograph index -> FMU ref


class FmuSet:
    """The FMUs of a sweep by reference "<sha256 prefix>/<file name>", with their bytes."""

    def __init__(self):
        self.files: dict[str, bytes] = {}
        self.ours: dict[str, str] = {}  # model ("Catenary", "Pantograph") -> ref

    def add(self, path: Path) -> str:
        data = Path(path).read_bytes()
        ref = f"{hashlib.sha256(data).hexdigest()[:REF_DIGITS]}/{Path(path).name}"
        self.files[ref] = data
        return ref

    def add_ours(self, paths: Mapping[str, Path]) -> None:
        self.ours = {model: self.add(p) for model, p in paths.items()}

    def digest(self) -> str:
        """One name for the whole set (the same FMUs, the same name)."""
        return hashlib.sha256("\0".join(sorted(self.files)).encode()).hexdigest()[:REF_DIGITS]

    @staticmethod
    def write(files: Mapping[str, bytes], store: Path) -> None:
        """Every FMU into store/<ref>, atomically; one already there (same content, by its
        name) is left as it is."""
        for ref, data in files.items():
            target = store / ref
            if target.is_file() and target.stat().st_size == len(data):
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".part-")
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, target)


def _point_inputs(base: Path, data: dict) -> tuple[Path | None, list[tuple[int, dict, Path]]]:
    """The files a point's scenario data names besides itself, as paths beside `base`: its line
    file (None for a preset) and its vendor FMUs as (pantograph index, its section, path)."""
    def beside(name: str) -> Path:
        path = Path(name)
        return path if path.is_absolute() else base.parent / path

    line = data.get("line")
    line_file = (beside(line["file"]) if isinstance(line, dict) and isinstance(line.get("file"), str)
                 else None)
    pans = data.get("pantograph", [])
    vendors = [(k, pan, beside(pan["fmu"]))
               for k, pan in enumerate([pans] if isinstance(pans, dict) else pans)
               if isinstance(pan, dict) and isinstance(pan.get("fmu"), str) and pan["fmu"]]
    return line_file, vendors


def ship_point(base: Path, overrides: Sequence[str], fmus: FmuSet) -> ShippedRun:
    """The point as data: the base scenario's data with the overrides applied, its line file(s)
    read, its vendor FMUs added to `fmus` and named by reference."""
    base = Path(base).resolve()
    data = apply_overrides(read_scenario_data(base), overrides)
    line_file, pans = _point_inputs(base, data)
    files: dict[str, bytes] = {}
    if line_file is not None:
        files, data["line"]["file"] = line_bundle(line_file)
    vendors = {}
    for k, pan, path in pans:
        vendors[k] = pan["fmu"] = fmus.add(path)
    return ShippedRun(str(base), tuple(overrides), data, files, vendors)


_DIGESTS: dict[tuple, str] = {}  # (path, size, mtime) -> sha256 of the content


def file_digest(path: Path) -> str:
    """sha256 of a file's content (remembered while its size and time stay the same)."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        _DIGESTS[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return _DIGESTS[key]


def point_files(base: Path, overrides: Sequence[str]) -> list[tuple[str, str]]:
    """(role, sha256) of the files a point reads besides its scenario file: its line file and
    every file that one extends, its vendor FMUs; [] for a point with none (or a scenario that
    cannot be read: its run names the problem)."""
    base = Path(base).resolve()
    try:
        data = apply_overrides(read_scenario_data(base), overrides)
    except Exception:  # noqa: BLE001 - the run itself reports a bad scenario
        return []
    line_file, pans = _point_inputs(base, data)
    out = []
    if line_file is not None:
        try:
            files = line_bundle(line_file)[0]
        except OSError:
            files = {}
        out += [(f"line:{name}", hashlib.sha256(b).hexdigest()) for name, b in sorted(files.items())]
    for k, _, path in pans:
        try:
            out.append((f"fmu:{k}", file_digest(path)))
        except OSError:
            pass
    return out


def line_bundle(path: Path) -> tuple[dict[str, bytes], str]:
    """A line definition file and every file it `extends` (a name that is a file beside it;
    a preset name is installed with the models and is not sent), as {name: bytes} with names
    relative to the folder that holds them all, and the name of the first file."""
    found: dict[Path, bytes] = {}
    todo = [path.resolve()]
    while todo:
        here = todo.pop()
        if here in found:
            continue
        found[here] = here.read_bytes()
        try:
            base = tomllib.loads(found[here].decode("utf-8")).get("line", {}).get("extends")
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, AttributeError):
            base = None  # the worker's line check names what is wrong with it
        if isinstance(base, str) and (here.parent / base).is_file():
            todo.append((here.parent / base).resolve())
    root = Path(os.path.commonpath([p.parent for p in found]))
    return ({p.relative_to(root).as_posix(): b for p, b in found.items()},
            path.resolve().relative_to(root).as_posix())


def unpack(shipped: ShippedRun, store: Path, scratch: Path) -> Scenario:
    """The scenario of a shipped run on a worker: its line files written under scratch (once
    per content), its vendor FMUs taken from store, checked as `load_run_scenario` checks a
    file. Raises ScenarioError."""
    data = dict(shipped.scenario)
    bundle = scratch
    if shipped.line_files:
        bundle = _write_bundle(shipped.line_files, scratch)
    if shipped.vendor_fmus:
        pans = data["pantograph"]
        pans = [dict(pans)] if isinstance(pans, Mapping) else [dict(p) for p in pans]
        for k, ref in shipped.vendor_fmus.items():
            pans[k]["fmu"] = str(store / ref)
        data["pantograph"] = pans
    return checked_scenario(data, shipped.origin, bundle, shipped.overrides)


def _write_bundle(files: Mapping[str, bytes], scratch: Path) -> Path:
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name] + b"\0")
    folder = scratch / f"lines-{h.hexdigest()[:REF_DIGITS]}"
    if folder.is_dir():
        return folder
    scratch.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=scratch, prefix=".part-"))
    for name, data in files.items():
        (tmp / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp / name).write_bytes(data)
    try:
        tmp.rename(folder)
    except OSError:  # another run of the same lines was faster: same content
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
    return folder
