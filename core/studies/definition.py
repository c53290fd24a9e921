"""A study's definition: a base config × a grid of overrides × named variants, expanded into cases.

A case is keyed by the stable hash of its resolved config (:func:`case_id`), so
a study can be resumed case by case and a table row traced to its config.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import load_config, parse_toml, set_dotted
from ..errors import ConfigError, reject_unknown
from ..manager import PluginManager, default_manager


@dataclass
class Case:
    case_id: str
    config: dict  # fully resolved
    grid: dict  # grid key -> value of this case
    variant: str


@dataclass
class Study:
    name: str
    base: dict  # raw base config (before validation)
    grid: dict[str, list]  # dotted key -> values, in file order
    variants: list[tuple[str, dict]]  # (name, {dotted key: value})
    source: str | None = None
    settings: dict = field(default_factory=dict)
    executor: dict | None = None  # the [executor] table: name and options
    #: variant name -> {dotted key: accepted values}: the variant runs only at grid points (with the base) where
    #: every key has one of its values, e.g. a QP backend's variants only where formulation.name = "decoupled"
    when: dict[str, dict[str, list]] = field(default_factory=dict)

    def _points(self) -> Iterator[tuple[dict, str, dict]]:
        """(grid point, variant name, its overrides) of every case, in a stable order."""
        keys = list(self.grid)
        for values in itertools.product(*(self.grid[k] for k in keys)):
            point = dict(zip(keys, values, strict=True))
            for variant, overrides in self.variants or [("default", {})]:
                if self._applies(variant, point):
                    yield point, variant, overrides

    def _applies(self, variant: str, point: dict) -> bool:
        for key, accepted in self.when.get(variant, {}).items():
            value = point[key] if key in point else _dotted_value(self.base, key)
            if value not in accepted:
                return False
        return True

    def cases(self, plugins: PluginManager | None = None) -> Iterator[Case]:
        """Every combination of grid values × variants (where a variant's ``when`` holds), validated, in order."""
        plugins = plugins or default_manager()
        for point, variant, overrides in self._points():
            raw = copy.deepcopy(self.base)
            for key, value in {**point, **overrides}.items():
                set_dotted(raw, key.split("."), value, origin="the study key " + repr(key))
            try:
                config = load_config(raw, plugins=plugins).to_dict()
            except ConfigError as exc:
                where = ", ".join(f"{k}={v!r}" for k, v in point.items())
                raise ConfigError(
                    exc.key, f"{exc.problem} (study case {where}, variant {variant!r})", accepted=exc.accepted
                ) from None
            yield Case(case_id(config), config, point, variant)

    @property
    def n_cases(self) -> int:
        """How many cases the study defines: grid sizes × variants, less the points a variant's ``when`` skips."""
        upper = math.prod(len(v) for v in self.grid.values()) * max(1, len(self.variants))
        if not self.when or upper > MAX_CASES:  # too many either way: not counted one by one
            return upper
        return sum(1 for _ in self._points())

    def fingerprint(self) -> str:
        """Hash of what decides the cases (name, base, grid, variants; not where or how they run)."""
        definition = {k: v for k, v in self.to_dict().items() if k != "executor"}
        return hashlib.sha256(json.dumps(definition, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"study": {"name": self.name, **self.settings}, "base": self.base, "grid": self.grid}
        if self.variants:
            out["variants"] = [
                {"name": n, **o, **({"when": self.when[n]} if n in self.when else {})} for n, o in self.variants
            ]
        if self.executor:
            out["executor"] = self.executor
        return out


def case_id(config: Mapping) -> str:
    """Stable hash of a resolved config (sorted-key JSON)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


MAX_CASES = 100_000
"""Most cases one study may define: each is validated before the first runs (about 1.3 ms a case), and a
larger grid is more often a typo (a range of 10⁸ seeds) than a plan; split a larger one into several studies."""


def _grid_values(key: str, spec: Any) -> list:
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(
                f"grid.{key}", "empty list", accepted="a non-empty list of values or {range = [start, stop]}"
            )
        return spec
    if isinstance(spec, dict) and set(spec) == {"range"}:
        r = spec["range"]
        if not (
            isinstance(r, list) and len(r) in (2, 3) and all(isinstance(v, int) and not isinstance(v, bool) for v in r)
        ):
            raise ConfigError(
                f"grid.{key}.range",
                f"got {r!r}",
                accepted="[start, stop] or [start, stop, step] integers (stop excluded)",
            )
        if len(r) == 3 and r[2] == 0:
            raise ConfigError(f"grid.{key}.range", f"{r!r} has step 0", accepted="a step other than 0")
        span = range(*r)
        if not span:
            raise ConfigError(f"grid.{key}.range", f"{r!r} is empty", accepted="start < stop")
        if len(span) > MAX_CASES:  # counted before any list is made of it
            raise ConfigError(
                f"grid.{key}.range", f"{r!r} has {len(span):,} values", accepted=f"at most {MAX_CASES:,} cases a study"
            )
        return list(span)
    return [spec]


def flatten_keys(table: Mapping, prefix: str = "") -> dict:
    """Nested tables to dotted keys: a variant's tables merge into the base config.

    An empty table is kept as a value: it *replaces* the base's table there
    (``"solver.options" = {}`` when a variant switches solvers).
    """
    out = {}
    for key, value in table.items():
        full = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict) and value:
            out.update(flatten_keys(value, full))
        else:
            out[full] = value
    return out


STUDY_KEYS = ("name", "description")
"""The keys of a study file's [study] table."""


def load_study(source: str | Path | Mapping) -> Study:
    """Read a study file: ``base`` (path or inline table), ``[grid]``, ``[[variants]]``, ``[study]``."""
    if isinstance(source, Mapping):
        raw, where, folder = dict(source), None, Path.cwd()
    else:
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(str(path), f"cannot read: {exc.strerror or exc}", accepted="a study TOML file") from None
        raw, where, folder = parse_toml(text, str(path)), str(path), path.parent
    reject_unknown(raw, ("base", "grid", "variants", "study", "executor"), problem="unknown study key")
    executor = raw.get("executor")
    if executor is not None and not isinstance(executor, dict):
        raise ConfigError(
            "executor", f"got {executor!r}", accepted="a table: name = 'local' | 'dask' | ..., and its options"
        )
    base = raw.get("base")
    if isinstance(base, str):
        base_path = (folder / base).resolve()
        try:
            base = parse_toml(base_path.read_text(encoding="utf-8"), str(base_path))
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(
                "base", f"cannot read {base_path}: {exc}", accepted="a UTF-8 config file, relative to the study file"
            ) from None
    if not isinstance(base, dict):
        raise ConfigError(
            "base", f"got {base!r}", accepted="a config path (relative to the study file) or an inline table"
        )
    grid_raw = raw.get("grid", {})
    if not isinstance(grid_raw, dict):
        raise ConfigError("grid", f"got {grid_raw!r}", accepted="a table of dotted keys")
    grid = {key: _grid_values(key, spec) for key, spec in grid_raw.items()}
    variants_raw = raw.get("variants", [])
    if not isinstance(variants_raw, list):
        raise ConfigError("variants", f"got {variants_raw!r}", accepted="[[variants]] tables, each with a name")
    variants, when = [], {}
    for i, entry in enumerate(variants_raw):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise ConfigError(f"variants[{i}].name", "missing", accepted="every variant has a name")
        overrides = flatten_keys({k: v for k, v in entry.items() if k not in ("name", "when")})
        clash = sorted(set(overrides) & set(grid))
        if clash:
            raise ConfigError(
                f"variants[{i}].{clash[0]}", "is also a grid key", accepted="a variant sets keys the grid does not vary"
            )
        if "when" in entry:
            when[entry["name"]] = _when(entry["when"], overrides, f"variants[{i}].when")
        variants.append((entry["name"], overrides))
    names = [n for n, _ in variants]
    if len(set(names)) != len(names):
        raise ConfigError("variants", f"duplicate names in {names}", accepted="unique variant names")
    settings = raw.get("study", {})
    if not isinstance(settings, dict):
        raise ConfigError("study", f"got {settings!r}", accepted="a table: name = '...', description = '...'")
    reject_unknown(settings, STUDY_KEYS, "study.")
    settings = dict(settings)
    name = settings.pop("name", Path(where).stem if where else "study")
    study = Study(str(name), base, grid, variants, where, settings, dict(executor) if executor else None, when)
    if study.n_cases > MAX_CASES:
        raise ConfigError("grid", f"defines {study.n_cases:,} cases", accepted=f"at most {MAX_CASES:,} cases a study")
    return study


def _when(table, overrides: dict, key: str) -> dict[str, list]:
    """A variant's ``when``: a table of dotted keys, each a value or a list of accepted values."""
    if not isinstance(table, dict) or not table:
        raise ConfigError(key, f"got {table!r}", accepted='a table such as { "formulation.name" = "decoupled" }')
    flat = flatten_keys(table)
    own = sorted(set(flat) & set(overrides))
    if own:
        raise ConfigError(f"{key}.{own[0]}", "is also set by the variant", accepted="a key the variant does not set")
    return {k: v if isinstance(v, list) else [v] for k, v in flat.items()}


def _dotted_value(table: Mapping, key: str):
    """The value at a dotted key of a raw config, or None where it is not set."""
    node: Any = table
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node
