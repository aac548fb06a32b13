"""The shipped trim library: trimmed flight conditions as data, so nothing needs a solver to start.

``xv15gym/data/trim_library.json`` holds, per entry, the trim's unknowns (``initial.
TRIM_UNKNOWNS``), its condition (``initial.TRIM_CONDITION``, SI) and its body specific force,
as the CasADi trim found them (``xv15 trim --library``, ``control_design/trim_library.py``, from
the points of ``control_design/data/trim_library.toml``). ``trim_library.provenance.json`` records
the data files and code it was made from; the library is refused when the aircraft data have
changed since (stale), or when the file does not match its record.

:func:`initial.from_trim` turns an entry (or a stack of entries) into a simulation ``State`` and
``Controls`` in pure JAX.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from xv15gym.model.initial import TRIM_CONDITION, TRIM_UNKNOWNS, from_trim
from xv15gym.model.params import (
    DATA_DIR,
    DEFAULT_AIRCRAFT,
    DataError,
    Params,
    check_provenance_record,
    data_files,
    files_fingerprint,
)
from xv15gym.model.pytree import replace
from xv15gym.model.types import Controls, State

LIBRARY_FILE = DATA_DIR / "trim_library.json"
PROVENANCE_FILE = DATA_DIR / "trim_library.provenance.json"
FORMAT = "xv15gym trim library 1"
# The condition of an entry in the units of the literature (kt, deg, ft, lb), as listed.
CONDITION_KEYS = (
    "airspeed_kt",
    "nacelle_deg",
    "flap_deg",
    "altitude_ft",
    "weight_lb",
    "gamma_deg",
    "turn_rate_deg_s",
    "gear",
)


def fingerprint_files(data_dir: Path = DATA_DIR) -> tuple[str, ...]:
    """The data files the trims depend on, relative to ``data_dir``: those the aircraft loader
    reads (``params.data_files``; the FCC's files do not enter a trim)."""
    return data_files(Path(data_dir) / DEFAULT_AIRCRAFT.name)


def data_fingerprint(data_dir: Path = DATA_DIR) -> str:
    """SHA-256 over the data files the trims depend on (names and contents)."""
    return files_fingerprint(data_dir, fingerprint_files(data_dir))


@dataclass(frozen=True)
class TrimEntry:
    """One trimmed flight condition.

    Attributes:
        name: unique name, e.g. ``hover_n90_0kt_0ft_13000lb``.
        group: the library group it belongs to (``hover``, ``corridor``, ``airplane``).
        condition: the condition in literature units (:data:`CONDITION_KEYS`; airspeed is CAS).
        z: (21,) trim unknowns, SI (``initial.TRIM_UNKNOWNS``).
        pv: (8,) condition vector, SI (``initial.TRIM_CONDITION``).
        accel_body: (3,) body specific force at the trim, m/s^2.
        residual: largest scaled trim residual at the solution.
        summary: a few figures of the trim for listings (pitch, power, ...).
    """

    name: str
    group: str
    condition: dict
    z: np.ndarray
    pv: np.ndarray
    accel_body: np.ndarray
    residual: float
    summary: dict


class TrimLibrary:
    """The entries of a trim library, looked up by name or selected by group and condition."""

    def __init__(self, entries: list[TrimEntry], path: Path, provenance: dict):
        self.entries = tuple(entries)
        self.path = path
        self.provenance = provenance
        self._by_name = {e.name: e for e in entries}

    def __len__(self) -> int:
        return len(self.entries)

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.entries]

    @property
    def groups(self) -> list[str]:
        return sorted({e.group for e in self.entries})

    def get(self, name: str) -> TrimEntry:
        """The entry called ``name``; KeyError listing the names there are otherwise."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(
                f"{self.path}: no trim library entry {name!r}; entries: {', '.join(self.names)}"
            ) from None

    def select(self, group: str | None = None, **condition: Any) -> list[TrimEntry]:
        """The entries of ``group`` (any with None) whose condition has the given values
        (``nacelle_deg=90``; a tuple (low, high) for a range, inclusive). ValueError naming the
        selection when nothing matches, or an unknown condition key."""
        bad = sorted(set(condition) - set(CONDITION_KEYS))
        if bad:
            raise ValueError(f"unknown trim condition key(s) {bad}; known: {list(CONDITION_KEYS)}")
        if group is not None and group not in self.groups:
            raise ValueError(f"{self.path}: no trim library group {group!r}; groups: {self.groups}")

        def match(e: TrimEntry) -> bool:
            for k, want in condition.items():
                v = e.condition[k]
                if isinstance(want, tuple):
                    if not want[0] - 1e-9 <= v <= want[1] + 1e-9:
                        return False
                elif abs(v - want) > 1e-9:
                    return False
            return True

        found = [e for e in self.entries if (group is None or e.group == group) and match(e)]
        if not found:
            raise ValueError(
                f"{self.path}: no trim library entry in group {group!r} with {condition}"
            )
        return found

    def arrays(self, entries: list[TrimEntry] | None = None) -> tuple[np.ndarray, ...]:
        """(z (n, 21), pv (n, 8), accel_body (n, 3)) of ``entries`` (default all), float64."""
        es = self.entries if entries is None else entries
        return (
            np.stack([e.z for e in es]),
            np.stack([e.pv for e in es]),
            np.stack([e.accel_body for e in es]),
        )


def library_text(entries: list[dict]) -> str:
    """The library file's text for ``entries`` (the generator's records): deterministic, floats
    written exactly (``repr``), so the same trims give the same bytes."""
    doc = {
        "format": FORMAT,
        "unknowns": list(TRIM_UNKNOWNS.names),
        "condition_vector": list(TRIM_CONDITION.names),
        "entries": entries,
    }
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"


def _vector(path: Path, name: str, key: str, v: Any, n: int) -> np.ndarray:
    if not (isinstance(v, list) and len(v) == n):
        raise DataError(f"{path}: entry {name!r}: {key} must be a list of {n} numbers")
    if not all(isinstance(a, int | float) and not isinstance(a, bool) for a in v):
        raise DataError(f"{path}: entry {name!r}: {key} holds a non-number")
    arr = np.asarray(v, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise DataError(f"{path}: entry {name!r}: {key} holds a non-finite value")
    return arr


def _parse(path: Path, doc: Any) -> list[TrimEntry]:
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise DataError(f"{path}: not a trim library of format {FORMAT!r}")
    if doc.get("unknowns") != list(TRIM_UNKNOWNS.names) or doc.get("condition_vector") != list(
        TRIM_CONDITION.names
    ):
        raise DataError(
            f"{path}: the trim library's layout differs from the model's (TRIM_UNKNOWNS, "
            "TRIM_CONDITION); regenerate it with `xv15 trim --library`"
        )
    raw = doc.get("entries")
    if not isinstance(raw, list) or not raw:
        raise DataError(f"{path}: the trim library has no entries")
    out, seen = [], set()
    for i, e in enumerate(raw):
        if not isinstance(e, dict):
            raise DataError(f"{path}: entry {i} is not an object")
        name = e.get("name")
        if not isinstance(name, str) or not name:
            raise DataError(f"{path}: entry {i} has no name")
        if name in seen:
            raise DataError(f"{path}: duplicate entry name {name!r}")
        seen.add(name)
        missing = sorted({"group", "condition", "z", "pv", "accel_body", "residual"} - set(e))
        if missing:
            raise DataError(f"{path}: entry {name!r} lacks {missing}")
        cond = e["condition"]
        if not isinstance(cond, dict) or sorted(cond) != sorted(CONDITION_KEYS):
            raise DataError(f"{path}: entry {name!r}: condition must have {list(CONDITION_KEYS)}")
        for k, v in cond.items():
            if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
                raise DataError(f"{path}: entry {name!r}: condition {k} is not a finite number")
        res = e["residual"]
        if not isinstance(res, int | float) or not math.isfinite(res):
            raise DataError(f"{path}: entry {name!r}: residual is not a finite number")
        out.append(
            TrimEntry(
                name=name,
                group=str(e["group"]),
                condition={k: float(v) for k, v in cond.items()},
                z=_vector(path, name, "z", e["z"], TRIM_UNKNOWNS.size),
                pv=_vector(path, name, "pv", e["pv"], TRIM_CONDITION.size),
                accel_body=_vector(path, name, "accel_body", e["accel_body"], 3),
                residual=float(res),
                summary=dict(e.get("summary", {})),
            )
        )
    return out


def check_provenance(
    path: Path = LIBRARY_FILE, provenance_path: Path = PROVENANCE_FILE, data_dir: Path = DATA_DIR
) -> dict:
    """The library's provenance record, checked against the library file and the data files.

    Raises:
        DataError: naming the file when the record is missing or malformed, when it does not
            describe this library file (edited by hand?), or when the aircraft data it was
            trimmed from have changed (stale).
    """
    return check_provenance_record(
        Path(path),
        Path(provenance_path),
        "library_sha256",
        lambda: data_fingerprint(data_dir),
        "trim library",
        "the aircraft data files changed since it was trimmed",
        "regenerate it with `xv15 trim --library`",
    )


def load_trim_library(path: str | Path | None = None, *, allow_stale: bool = False) -> TrimLibrary:
    """Load a trim library (default: the shipped one, checked against its provenance).

    Args:
        path: a library JSON (its provenance record is looked for beside it, as
            ``<stem>.provenance.json``, and checked when present; the shipped one must have it).
        allow_stale: accept a stale or unrecorded library with a warning instead of an error.

    Raises:
        DataError: naming the file for a missing, malformed or stale library.
    """
    lib = Path(path) if path is not None else LIBRARY_FILE
    if not lib.is_file():
        raise DataError(f"{lib}: trim library not found (run `xv15 trim --library`)")
    try:
        doc = json.loads(lib.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{lib}: malformed trim library ({exc})") from exc
    entries = _parse(lib, doc)
    prov_path = lib.with_name(lib.stem + ".provenance.json")
    rec: dict = {}
    if path is None or prov_path.is_file():
        try:
            rec = check_provenance(lib, prov_path)
        except DataError as exc:
            if not allow_stale:
                raise
            warnings.warn(str(exc), stacklevel=2)
    return TrimLibrary(entries, lib, rec)


class Start(NamedTuple):
    """A flight's start from a trim library entry: the aircraft at the entry's mass, the
    state and the controls (``initial.from_trim``)."""

    params: Params
    state: State
    controls: Controls


def start(
    entry: TrimEntry | str,
    params: Params,
    scas: bool | float = False,
    library: TrimLibrary | None = None,
) -> Start:
    """The simulation start of a trim library entry (or of its name, looked up in ``library``,
    default the shipped one) for the aircraft ``params`` (with or without an FCC): ``params``
    at the entry's mass, the trimmed state with the sensors settled and the FCC synchronised,
    and the trim's controls with the SAS on and the SCAS switch as given."""
    if isinstance(entry, str):
        entry = (library if library is not None else load_trim_library()).get(entry)
    dt = params.mass.dtype
    p = replace(params, mass=jnp.asarray(entry.pv[TRIM_CONDITION.index["mass"]], dt))
    x, c = from_trim(p, entry.z, entry.pv, entry.accel_body, scas=float(scas))
    return Start(p, x, c)
