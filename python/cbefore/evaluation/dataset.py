"""Data sets of labelled flights for the evaluation: a folder of logs or a ``manifest.json``.

* A folder: every file with a known log extension (``.tlog``, ``.ulg``, ``.bbl``, ``.csv``, ...)
  is a flight file; a file holding several logs (Betaflight ``.bbl``) gives one flight per log,
  named ``file#index``. When the folder holds a ``manifest.json``, the manifest is used.
* A ``manifest.json`` (as ``cbefore dataset`` writes it): ``{"flights": [{"file": ...}, ...]}``,
  ``file`` relative to the manifest's folder or absolute. An entry may carry a ``labels``
  object (``loc_time_s``, ``manoeuvre_start_s``, ``flyaway_time_s``, ``scenario``; seconds on
  the reader's ``t_s`` clock) that overrides the log's sidecar / attitude labels; this is how
  logs in read-only folders get a manoeuvre start.

Labels otherwise come from :func:`cbefore.labels.labels_for` (sidecar, then attitude, under
the label rule given: eq. 1 by default).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cbefore.errors import ConfigError, LogReadError
from cbefore.labels import EQ1, FlightLabels, LabelRule, labels_for
from cbefore.sources import FORMATS, RotorSpeedLog, read_log

__all__ = [
    "FlightSpec",
    "LoadedFlight",
    "category_of",
    "find_flights",
    "load_flight_file",
]

#: Largest manifest read, bytes.
MAX_MANIFEST_BYTES = 64 * 1024 * 1024

_EXTENSIONS = tuple(ext for exts in FORMATS.values() for ext in exts)


@dataclass(frozen=True)
class FlightSpec:
    """One flight file of a data set (may hold several logs)."""

    path: str
    labels: dict[str, Any] | None = None  # manifest override
    seed: int | None = None
    platform: str | None = None
    scenario: str | None = None

    @property
    def name(self) -> str:
        """File name, the flight's identity in tables and provenance checks."""
        return Path(self.path).name


@dataclass(frozen=True)
class LoadedFlight:
    """One log with its labels."""

    name: str
    log: RotorSpeedLog
    labels: FlightLabels

    @property
    def category(self) -> str:
        """``loc``, ``nominal`` or ``flyaway``."""
        return category_of(self.labels)


def category_of(labels: FlightLabels) -> str:
    """``flyaway`` (a flyaway label), ``loc`` (a LOC label), else ``nominal``.

    The labels decide, not the scenario's name: a flyaway-scenario flight that crashes before it
    climbs away has only a LOC label, and LOC is then the event to warn before; one that never
    reaches either label is a nominal flight."""
    if labels.flyaway_time_s is not None:
        return "flyaway"
    if labels.loc_time_s is not None:
        return "loc"
    return "nominal"


def _opt_num(d: dict[str, Any], key: str, where: str) -> float | None:
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(f"{where}: `{key}` must be a number or null, got {v!r}")
    return float(v)


def _contained(f: Path, root: Path, where: str) -> Path:
    """``f`` (relative to ``root``, or absolute) resolved, refused when it leaves ``root``:
    a manifest names files, and a data set handed on must not read beyond what its user gave
    (``..``, absolute paths, symlinks out of the folder)."""
    full = (root / f).resolve()
    if not full.is_relative_to(root.resolve()):
        raise ConfigError(
            f"{where}: `{f}` is outside {root}; manifest files must lie in the manifest's "
            "folder (or under the --data-root given)"
        )
    return full


def _from_manifest(path: Path, data_root: Path | None = None) -> list[FlightSpec]:
    try:
        if path.stat().st_size > MAX_MANIFEST_BYTES:
            raise ConfigError(f"{path}: manifest is too large")
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"{path}: cannot read manifest: {e}") from e
    flights = doc.get("flights") if isinstance(doc, dict) else None
    if not isinstance(flights, list):
        raise ConfigError(f"{path}: manifest has no `flights` list")
    base = data_root if data_root is not None else path.parent
    specs: list[FlightSpec] = []
    for i, entry in enumerate(flights):
        where = f"{path}: flights[{i}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
            raise ConfigError(f"{where}: needs a `file` string")
        full = _contained(Path(entry["file"]), base, where)
        labels = entry.get("labels")
        if labels is not None:
            if not isinstance(labels, dict):
                raise ConfigError(f"{where}: `labels` must be an object")
            for key in ("loc_time_s", "manoeuvre_start_s", "flyaway_time_s"):
                _opt_num(labels, key, where)
        seed = entry.get("seed")
        specs.append(
            FlightSpec(
                path=str(full),
                labels=labels,
                seed=seed if isinstance(seed, int) and not isinstance(seed, bool) else None,
                platform=entry.get("platform") if isinstance(entry.get("platform"), str) else None,
                scenario=entry.get("scenario") if isinstance(entry.get("scenario"), str) else None,
            )
        )
    return specs


def find_flights(
    dataset: str | os.PathLike[str], data_root: str | os.PathLike[str] | None = None
) -> list[FlightSpec]:
    """The flight files of ``dataset`` (a folder or a manifest.json), in a stable order.

    A manifest's ``file`` entries resolve against its own folder, or ``data_root`` when given,
    and may not leave it (:class:`ConfigError`)."""
    p = Path(dataset)
    if not p.exists():
        raise ConfigError(f"data set {p} does not exist")
    root = None
    if data_root is not None:
        root = Path(data_root)
        if not root.is_dir():
            raise ConfigError(f"--data-root {root} is not a folder")
    if p.is_file():
        if p.suffix.lower() == ".json":
            return _from_manifest(p, root)
        return [FlightSpec(path=str(p))]
    if (p / "manifest.json").is_file():
        return _from_manifest(p / "manifest.json", root)
    files = sorted(
        f
        for f in p.iterdir()
        if f.is_file() and f.suffix.lower() in _EXTENSIONS and not f.name.endswith(".labels.json")
    )
    if not files:
        raise ConfigError(f"{p}: no flight logs ({', '.join(_EXTENSIONS)}) and no manifest.json")
    return [FlightSpec(path=str(f)) for f in files]


def _override(labels: dict[str, Any], where: str) -> FlightLabels:
    scenario = labels.get("scenario")
    return FlightLabels(
        loc_time_s=_opt_num(labels, "loc_time_s", where),
        manoeuvre_start_s=_opt_num(labels, "manoeuvre_start_s", where),
        scenario=str(scenario) if scenario is not None else None,
        source="manifest",
        flyaway_time_s=_opt_num(labels, "flyaway_time_s", where),
    )


def load_flight_file(spec: FlightSpec, rule: LabelRule = EQ1) -> list[LoadedFlight]:
    """Reads every log of ``spec`` with its labels (``rule``: which attitude excursions are
    LOC; a manifest's explicit labels are used as given). Raises LogReadError."""
    if not Path(spec.path).is_file():
        raise LogReadError(spec.path, "flight file not found")
    logs = read_log(spec.path)
    out: list[LoadedFlight] = []
    for log in logs:
        name = spec.name if len(logs) == 1 else f"{spec.name}#{log.index}"
        labels = _override(spec.labels, spec.path) if spec.labels else labels_for(log, rule)
        out.append(LoadedFlight(name=name, log=log, labels=labels))
    return out
