"""TOML configs: parse, apply ``--set`` overrides, validate, fill defaults.

The resolved config names every plugin and every option explicitly; it is
stored in each result so a run can be reproduced from its JSON alone.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError, closest, reject_unknown
from .manager import PluginManager, default_manager
from .options import Option, in_range, non_negative, resolve_options
from .scene import MAX_OBSTACLES

# section -> (plugin kind, key that names the plugin, default plugin name)
PLUGIN_SECTIONS: dict[str, tuple[str, str, str | None]] = {
    "robot": ("robot", "name", None),
    "scenario": ("scenario", "name", "explicit"),
    "transcription": ("transcription", "name", "multiple_shooting"),
    "formulation": ("formulation", "name", "decoupled"),
    "broad_phase": ("broad_phase", "backend", "analytic"),
    "solver": ("nlp_solver", "name", "ipopt"),
    "initial_guess": ("initial_guess", "name", "straight_line"),
}
# hyperplanes.<slot> -> default backend
HYPERPLANE_SLOTS: dict[str, str] = {
    "in_collision": "lssvm",
    "collision_free": "closest_points",
}  # closest_points: the QP-SVM plane without a QP

FILTER_OPTIONS: dict[str, Option] = {
    "broad_phase_ls": Option(
        0.15, "float", "d_bp,1: while LS-SVM is active, pairs farther than this keep their hyperplane", non_negative
    ),
    "broad_phase_qp": Option(
        0.15, "float", "d_bp,2: while QP-SVM is active, pairs farther than this keep their hyperplane", non_negative
    ),
    "trust_region_deg": Option(
        5.0, "float", "θ_tr in degrees: a new normal within this angle of the old one is discarded", non_negative
    ),
    "collision_tolerance": Option(
        1e-6,
        "float",
        "the update treats the trajectory as in collision (LS-SVM) when a distance < -collision_tolerance (the "
        "paper: 0; see docs/method.md)",
        non_negative,
    ),
    "eligible": Option(
        "distance_or_slack",
        "str",
        "which pairs an update may move: 'distance' (the paper: within the broad-phase threshold) or "
        "'distance_or_slack' (also those whose current hyperplane constraint is within it: a plane that holds the "
        "trajectory back while its obstacle is far; docs/clutter.md)",
        choices=("distance", "distance_or_slack"),
    ),
}
CERTIFY_OPTIONS: dict[str, Option] = {
    "tolerance": Option(
        1e-6,
        "float",
        "slack on the clearance test: collision-free when min_clearance >= margin - tolerance",
        non_negative,
    ),
    "margin": Option(
        0.0,
        "float",
        "required clearance in metres: the certificate demands it, and the hyperplane rows keep it (the robot's "
        "primitives planned as grown by it)",
        non_negative,
    ),
    "refine": Option(
        10, "int", "sub-steps per interval for the check between samples (1: samples only)", in_range(1, 1000)
    ),
    "backend": Option(
        "auto",
        "str",
        "exact-geometry backend of the check: 'auto' (coal where installed, else analytic) or a broad-phase plugin "
        "name",
    ),
    "between_samples": Option(
        "fail",
        "str",
        "a trajectory clear at the samples that penetrates an obstacle between them (found at a sub-step), or whose "
        "proven clearance between them does not reach the margin: 'fail' (status inter_sample_collision or "
        "unproven_between_samples, not a success) or 'warn' (a success, flagged; the paper's sample-only view)",
        choices=("fail", "warn"),
    ),
    "screen": Option(
        0.25,
        "float",
        "the backend re-checks only the samples that the vectorised exact analytic kernel puts within this distance "
        "(m) of an obstacle; inf: it checks every sample",
        non_negative,
        allow_inf=True,
    ),
}
MPC_OPTIONS: dict[str, Option] = {
    "steps": Option(200, "int", "most re-plans of `sephyr mpc` (the step budget)", in_range(1, 100000)),
    "period": Option(
        0.0,
        "float",
        "control period (s): each step executes the plan followed for this long, across or within its intervals "
        "as the transcription moves the robot, then re-plans; 0: `apply` intervals of the first plan",
        non_negative,
    ),
    "apply": Option(
        1, "int", "with period = 0: the period is this many intervals of the first plan", in_range(1, 10000)
    ),
    "goal_tolerance": Option(
        0.05, "float", "the loop ends when the robot's terminal-constraint residual is at most this (m)", non_negative
    ),
    "warm_start": Option(
        True, "bool", "start each re-plan from the previous plan and its hyperplanes, shifted by the steps applied"
    ),
    "refine": Option(
        10, "int", "sub-steps per executed interval at which the executed motion is checked", in_range(1, 1000)
    ),
    "horizon": Option(
        "shrinking",
        "str",
        "'shrinking': each re-plan's horizon is what is left of the first (transcription.horizon), down to "
        "min_horizon (at least one period), so the robot arrives when first planned; 'receding': every re-plan "
        "keeps the full horizon, and reaches the goal by the same time (what is left of the first plan's, at "
        "least min_horizon) and rests there for the rest of it, so the robot arrives when first planned and each "
        "plan shows it can stay",
        choices=("shrinking", "receding"),
    ),
    "state_noise": Option(
        0.0,
        "float",
        "execution noise: over each period the robot's state drifts from its plan by a seeded random offset, "
        "normal with this standard deviation per state entry (the state's units: m for holonomic2d), growing "
        "linearly over the period; 0: the robot executes its plans exactly",
        non_negative,
    ),
    "prediction": Option(
        "exact",
        "str",
        "what each re-plan knows of the obstacles' motion: 'exact' (the true motion) or 'constant_velocity' (each "
        "obstacle's pose and velocity at the re-plan's time, extrapolated); the executed motion is always "
        "certified against the true obstacles",
        choices=("exact", "constant_velocity"),
    ),
    "obstacle_walk": Option(
        0.0,
        "float",
        "the true motion of every moving obstacle departs from the config's by a seeded random walk: the standard "
        "deviation of its velocity change per period (m/s, each axis); with prediction = 'exact' every re-plan knows "
        "the walk (the coupled formulation, which cannot take its bends inside intervals, is refused at the start)",
        non_negative,
    ),
    "disturbance": Option(
        "normal",
        "str",
        "the law of state_noise and obstacle_walk: 'normal' (standard deviations) or 'bounded' (uniform within "
        "plus or minus each, per entry and axis): with bounded disturbances and a certify.margin that covers "
        "their bound, every executed motion is clear, and a loop with no safe action stops before it (docs/moving.md)",
        choices=("normal", "bounded"),
    ),
    "seed": Option(0, "int", "seed of the execution noise and of the obstacles' random walk", in_range(0, 2**31 - 1)),
    "warm_duals": Option(
        True,
        "bool",
        "with warm_start, start each re-plan from the previous plan's multipliers too, where the solver takes them "
        "(Ipopt: warm_start_init_point with mu_init 1e-6; sqpmethod: its first round's; Fatrop: none)",
    ),
    "warm_planes": Option(
        "auto",
        "str",
        "with warm_start, the hyperplanes a re-plan solved to convergence starts from: 'classified' (classified "
        "afresh along the shifted plan, as a cold solve's are along its guess), 'shifted' (the previous plan's, "
        "shifted by the time executed, their offsets at the obstacles' support now) or 'auto': the solver "
        "plugin's choice (NLPSolver.warm_planes: Ipopt, whose warm start holds the previous rows' multipliers, "
        "'shifted'; Fatrop and sqpmethod 'classified'); real-time iterations always start from the planes their "
        "preparation left",
        choices=("auto", "classified", "shifted"),
    ),
    "real_time": Option(
        False,
        "bool",
        "real-time iterations: after the first plan (solved to convergence), each re-plan is one iteration of the "
        "solver (sqpmethod: one QP) from the shifted plan and its hyperplanes, followed only when it is a motion "
        "and exact geometry certifies it, else the last certified plan; the hyperplane update after its QP runs "
        "once the plan is out (each step's preparation_time_s, apart from solve_time_s); needs warm_start and a "
        "solver with real_time()",
    ),
    "min_horizon": Option(
        0.0,
        "float",
        "the shortest horizon a shrinking re-plan gets, or time a receding one gets to reach the goal (s), never "
        "less than one period: below it the arrival recedes (0: one period, so that the robot arrives when first "
        "planned)",
        non_negative,
    ),
}
"""The ``[mpc]`` section: read by ``sephyr mpc`` (:mod:`sephyr.mpc`) only, and recorded only when given."""
SECTIONS = (*PLUGIN_SECTIONS, "hyperplanes", "filters", "certify", "mpc")


@dataclass
class Config:
    """A validated config with every default filled in."""

    data: dict
    source: str | None = None
    text: str | None = field(default=None, repr=False)
    overridden: tuple[str, ...] = ()  # keys set with --set

    def __getitem__(self, section: str) -> dict:
        return self.data[section]

    def locate(self, exc: ConfigError) -> ConfigError:
        """``exc`` pointing at where its key came from: ``(from --set)`` or the file's line."""
        return locate(exc, self.text, self.overridden, self.data)

    def to_dict(self) -> dict:
        return copy.deepcopy(self.data)


def load_config(
    source: str | Path | Mapping | Config,
    overrides: list[str] | tuple[str, ...] = (),
    *,
    plugins: PluginManager | None = None,
) -> Config:
    """Read (path) or take (dict) a config, apply ``section.key=value`` overrides, validate it."""
    if isinstance(source, Config) and not overrides:
        return source
    text = None
    name = None
    if isinstance(source, Config):
        raw = copy.deepcopy(source.data)
        name, text = source.source, source.text
    elif isinstance(source, Mapping):
        raw = copy.deepcopy(dict(source))
    else:
        path = Path(source)
        name = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(name, "file not found", accepted="a path to a TOML config") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(name, f"cannot read: {exc}", accepted="a UTF-8 TOML file") from None
        raw = parse_toml(text, name)
    overridden = tuple(apply_override(raw, item) for item in overrides)
    if isinstance(source, Config):
        overridden = source.overridden + overridden
    manager = plugins or default_manager()
    try:
        data = resolve(raw, manager)
    except ConfigError as exc:
        raise locate(exc, text, overridden, raw) from None
    return Config(data, name, text, overridden)


def locate(
    exc: ConfigError, text: str | None, overridden: tuple[str, ...] = (), data: Mapping | None = None
) -> ConfigError:
    """Mark an error whose key was set with --set, else attach the key's line in the TOML text.

    A key is from --set when --set wrote it, a part of it (``--set a.b=…``, error on ``a.b.c``) or something
    inside it (``--set a.b.c=…``, error on ``a.b``: ``b`` is no key of ``a``).  ``data``: the config the
    error is about (--set applied), which names the chosen plugins: an option a plugin sees as ``section.option``
    but that sits in its own table is named as written there (``section.<plugin>.option``).
    """
    if "(from --set)" in exc.key:
        return exc
    if any(_within(exc.key, k) or _within(k, exc.key) for k in overridden):
        return exc.with_key(f"{exc.key} (from --set)")
    # a plugin's option set in its own table (--set solver.sqpmethod.qpsol=…) is keyed as the plugin sees it
    # (solver.qpsol): name the key that was set
    for k in overridden:
        parts = k.split(".")
        if len(parts) >= 3 and _within(exc.key, ".".join([parts[0], *parts[2:]])):
            return exc.with_key(f"{parts[0]}.{parts[1]}.{exc.key[len(parts[0]) + 1 :]} (from --set)")
    if exc.line is None and text is not None:
        written = _in_plugin_table(tomllib.loads(text), data or {}, exc.key)
        if written is not None:
            exc = exc.with_key(written)
        line = find_line(text, exc.key)
        if line is not None:
            return exc.with_line(line)
    return exc


def _in_plugin_table(written: Mapping, data: Mapping, key: str) -> str | None:
    """``key`` (``section.option``, as the plugin sees it) as the file ``written`` writes it, in the chosen plugin's
    own table (``section.<plugin>.option``, resolve_plugin_section; ``data`` names the plugin), if that table
    holds the option; else None."""
    parts = key.split(".")
    node, chosen = written, data
    for cut in range(1, len(parts)):
        node = node.get(parts[cut - 1]) if isinstance(node, Mapping) else None
        chosen = chosen.get(parts[cut - 1]) if isinstance(chosen, Mapping) else None
        if not isinstance(node, Mapping) or not isinstance(chosen, Mapping):
            return None
        name = chosen.get("name", chosen.get("backend"))
        table = node.get(name) if isinstance(name, str) else None
        if isinstance(table, Mapping) and parts[cut].split("[")[0] in table:
            return ".".join([*parts[:cut], name, *parts[cut:]])
    return None


def to_toml(data: Mapping) -> str:
    """TOML text of a config-like table: what ``sephyr check`` prints and studies write.

    TOML has no null: None values are left out.
    """
    import tomli_w

    def drop_none(value):
        if isinstance(value, Mapping):
            return {k: drop_none(v) for k, v in value.items() if v is not None}
        if isinstance(value, (list, tuple)):
            return [drop_none(v) for v in value]
        return value

    return tomli_w.dumps(drop_none(data))


MAX_DEPTH = 32
"""Deepest nesting of tables and arrays a config may have (sephyr's own configs need 5)."""


MAX_CONFIG_CHARS = 4_000_000
"""Largest config or study file: 2 000 obstacles take about 0.2 MB (20 000, the limit, 2 MB); parsing 10 MB
took 6-12 s before the obstacle limit could even be checked."""


def parse_toml(text: str, name: str = "<config>") -> dict:
    if len(text) > MAX_CONFIG_CHARS:
        raise ConfigError(
            name,
            f"is {len(text) / 1e6:.1f} million characters long",
            accepted=f"files up to {MAX_CONFIG_CHARS / 1e6:g} million characters (at most {MAX_OBSTACLES} obstacles)",
        )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        message = str(exc)
        match = re.search(r"line (\d+)", message)
        line = int(match.group(1)) if match else None
        raise ConfigError(name, f"invalid TOML: {message}", accepted="TOML (https://toml.io)", line=line) from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ConfigError(
            name, "nested too deeply for the TOML parser", accepted=f"at most {MAX_DEPTH} levels"
        ) from None
    check_depth(data, name)
    return data


def check_depth(value: Any, where: str) -> None:
    """Refuse nesting deeper than :data:`MAX_DEPTH` (iteratively: the check itself must not recurse)."""
    stack = [(value, where, 0)]
    while stack:
        node, key, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ConfigError(key, f"nested more than {MAX_DEPTH} levels deep", accepted=f"at most {MAX_DEPTH} levels")
        if isinstance(node, Mapping):
            stack.extend((v, f"{key}.{k}" if key else str(k), depth + 1) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, f"{key}[{i}]", depth + 1) for i, v in enumerate(node))


def apply_override(raw: dict, item: str) -> str:
    """``--set a.b=value``: value is parsed as a TOML value, else taken as a string; returns the key."""
    if not isinstance(item, str) or "=" not in item:
        raise ConfigError("--set", f"got {item!r}", accepted="section.key=value, e.g. transcription.N=40")
    key, _, text = item.partition("=")
    parts = [p.strip() for p in key.strip().split(".")]
    if len(parts) < 2 or not all(parts):
        raise ConfigError(
            "--set", f"key {key!r} has no section", accepted="section.key=value, e.g. solver.options.max_iter=100"
        )
    try:
        parsed = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        parsed = {"v": text.strip()}
    except RecursionError:
        raise ConfigError(
            f"{key.strip()} (from --set)",
            "nested too deeply for the TOML parser",
            accepted=f"at most {MAX_DEPTH} levels",
        ) from None
    if set(parsed) != {"v"}:  # "N=40\n[certify]..." would set N and drop the rest without a word
        raise ConfigError(
            f"{key.strip()} (from --set)",
            f"the value {text!r} holds more than one TOML value",
            accepted="one value per --set (repeat --set for more keys)",
        )
    check_depth(parsed["v"], f"{key.strip()} (from --set)")
    set_dotted(raw, parts, parsed["v"], origin="--set")
    return ".".join(parts)


_INDEXED = re.compile(r"^(.+?)((?:\[\d+\])+)$")


def set_dotted(raw: dict, parts: list[str], value: Any, *, origin: str) -> None:
    """``raw[a][b][c] = value`` for ``parts = [a, b, c]``, creating tables on the way.

    A part may index an existing array: ``obstacles[0]`` (``--set
    scenario.obstacles[0].radius=5``). ``origin`` names what set it in the
    error for a path through a value (``--set``, a study's grid or variant).
    """
    steps: list[str | int] = []
    for part in parts:
        indexed = _INDEXED.match(part)
        if indexed:
            steps.append(indexed.group(1))
            steps.extend(int(i) for i in re.findall(r"\d+", indexed.group(2)))
        else:
            steps.append(part)
    node: Any = raw
    path = ""
    for i, step in enumerate(steps[:-1]):
        path = f"{path}[{step}]" if isinstance(step, int) else (f"{path}.{step}" if path else step)
        if isinstance(step, int):
            if not isinstance(node, list) or step >= len(node):
                size = len(node) if isinstance(node, list) else 0
                raise ConfigError(path, f"{origin} indexes element {step} of {size}", accepted="an existing element")
            child = node[step]
        else:
            child = node.setdefault(step, [] if isinstance(steps[i + 1], int) else {})
        if not isinstance(child, (dict, list)) or (isinstance(child, list) and not isinstance(steps[i + 1], int)):
            raise ConfigError(
                path,
                f"is {child!r}, not a table, so {origin} cannot go inside it",
                accepted="a key path through tables",
            )
        node = child
    last = steps[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ConfigError(f"{path}[{last}]", f"{origin} indexes a missing element", accepted="an existing element")
    node[last] = copy.deepcopy(value)


def resolve(raw: Mapping[str, Any], plugins: PluginManager) -> dict:
    return _resolve(raw, plugins, SECTIONS, "unknown section")


#: the sections a bridge (:mod:`sephyr.bridges`) reads: the user's own OCP stands for the others
BRIDGE_SECTIONS = ("broad_phase", "solver", "hyperplanes", "filters", "certify")


def resolve_bridge(raw: Mapping[str, Any], plugins: PluginManager) -> dict:
    """A bridge's config: the sections of :data:`BRIDGE_SECTIONS`, with the keys, defaults and checks of a TOML
    config's."""
    return _resolve(raw, plugins, BRIDGE_SECTIONS, "unknown section (a bridge takes the rest from the user's OCP)")


def _resolve(raw: Mapping[str, Any], plugins: PluginManager, sections: tuple[str, ...], problem: str) -> dict:
    if not isinstance(raw, Mapping):
        raise ConfigError("<config>", f"got {type(raw).__name__}", accepted="a table of sections")
    reject_unknown(raw, sections, problem=problem)
    check_depth(raw, "")  # before any recursive walk of a dict handed in from Python
    _reject_non_finite(raw, "")
    data: dict[str, Any] = {}
    for section, (kind, selector, default) in PLUGIN_SECTIONS.items():
        if section in sections:
            data[section] = resolve_plugin_section(raw.get(section, {}), section, kind, selector, default, plugins)
    data["hyperplanes"] = _resolve_hyperplanes(raw, plugins)
    data["filters"] = resolve_options(FILTER_OPTIONS, raw.get("filters", {}), "filters")
    data["certify"] = resolve_options(CERTIFY_OPTIONS, raw.get("certify", {}), "certify")
    if "mpc" in raw:  # only then: every other config (and study fingerprint) stays as it was
        data["mpc"] = resolve_options(MPC_OPTIONS, raw["mpc"], "mpc")
    return data


def _resolve_hyperplanes(raw: Mapping[str, Any], plugins: PluginManager) -> dict:
    hyper = raw.get("hyperplanes", {})
    if not isinstance(hyper, Mapping):
        raise ConfigError("hyperplanes", f"got {hyper!r}", accepted="a table with in_collision and collision_free")
    reject_unknown(hyper, HYPERPLANE_SLOTS, "hyperplanes.")
    resolved = {
        slot: resolve_plugin_section(
            hyper.get(slot, {}), f"hyperplanes.{slot}", "hyperplane", "backend", default, plugins
        )
        for slot, default in HYPERPLANE_SLOTS.items()
    }
    in_collision = plugins.get("hyperplane", resolved["in_collision"]["backend"])
    if not in_collision.allows_penetration:
        raise ConfigError(
            "hyperplanes.in_collision.backend",
            f"{in_collision.name!r} cannot separate penetrating shapes, so it cannot start from a colliding guess",
            accepted=", ".join(repr(n) for n, c in plugins.registry("hyperplane") if c.allows_penetration),
        )
    return resolved


def resolve_plugin_section(
    table, section: str, kind: str, selector: str, default: str | None, plugins: PluginManager
) -> dict:
    """A plugin section: ``selector`` names the plugin, its options sit beside it, or in a table named after it.

    A section may hold a table per plugin of its kind (``[solver.ipopt]``, ``[solver.fatrop]``): the chosen
    plugin takes its own, the others are validated and left out of the resolved config, so one config carries
    the options of every solver a study or a ``--set solver.name=...`` switches between. The chosen plugin's
    options come from one place: its table, or the keys beside ``selector``.
    """
    if not isinstance(table, Mapping):
        raise ConfigError(section, f"got {table!r}", accepted=f"a table with '{selector}' naming a {kind} plugin")
    name = table.get(selector, default)
    registered = plugins.registry(kind).names()
    if name is None:
        raise ConfigError(
            f"{section}.{selector}", "missing required key", accepted=", ".join(repr(n) for n in registered)
        )
    cls = plugins.get(kind, name, key=f"{section}.{selector}")
    tables = {k: v for k, v in table.items() if k in registered and k not in cls.options and k != selector}
    beside = {k: v for k, v in table.items() if k != selector and k not in tables}
    unknown = sorted(set(beside) - set(cls.options))
    if unknown:
        keys = [selector, *sorted(cls.options)]
        raise ConfigError(
            f"{section}.{unknown[0]}",
            "unknown key",
            accepted=f"{', '.join(keys)}; or a table of options per {kind} plugin ({', '.join(registered)})",
            suggestion=closest(unknown[0], [*keys, *registered]),
        )
    for other, options in tables.items():  # every plugin's table is checked, chosen or not: a typo never waits
        other_cls = plugins.get(kind, other, key=f"{section}.{other}")
        resolve_options(other_cls.options, options, f"{section}.{other}")
    if name in tables and beside:
        first = sorted(beside)[0]
        raise ConfigError(
            f"{section}.{first}",
            f"is set beside {selector!r}, but {name!r} takes its options from {section}.{name}",
            accepted=f"{section}.{name}.{first} (one place for a plugin's options)",
        )
    options = resolve_options(cls.options, tables.get(name, beside), f"{section}.{name}" if name in tables else section)
    return {selector: name, **options}


def _reject_non_finite(node: Any, path: str) -> None:
    """NaN/inf are never meaningful in a config (TOML allows them): reject them early."""
    if isinstance(node, float) and not math.isfinite(node):
        # inf is a legitimate "no bound" for a few options; they say so in their schema
        if not math.isinf(node):
            raise ConfigError(path or "<config>", f"got {node!r}", accepted="a finite number")
    elif isinstance(node, Mapping):
        for key, value in node.items():
            _reject_non_finite(value, f"{path}.{key}" if path else str(key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            _reject_non_finite(value, f"{path}[{i}]")


# Linear-time patterns (possessive quantifiers, no overlapping runs): a 10 MB line must not take minutes.
def _within(key: str, prefix: str) -> bool:
    return key == prefix or key.startswith(prefix + ".") or key.startswith(prefix + "[")


_HEADER = re.compile(r"^\s*+(\[\[?+)([^\]]++)\]\]?+\s*+(?:#.*+)?$")
_ASSIGN = re.compile(r"^\s*+([A-Za-z0-9_\-\"'.]++)\s*+=")
_INNER_KEY = re.compile(r"(?<![A-Za-z0-9_])([A-Za-z0-9_]++)\s*+=")


def find_line(text: str, key: str) -> int | None:
    """Best-effort line number of a dotted key path (``a.b[2].c``) in TOML text."""
    wanted = key
    candidates: dict[str, int] = {}
    table = ""
    counts: dict[str, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            name = header.group(2).strip().replace('"', "")
            if header.group(1) == "[[":
                index = counts.get(name, 0)
                counts[name] = index + 1
                table = f"{name}[{index}]"
            else:
                table = name
            candidates.setdefault(table, number)
            continue
        assign = _ASSIGN.match(line)
        if assign:
            k = assign.group(1).replace('"', "").replace("'", "")
            full = f"{table}.{k}" if table else k
            candidates.setdefault(full, number)
            for inner in _INNER_KEY.findall(line, assign.end()):
                candidates.setdefault(f"{full}.{inner}", number)
    while wanted:
        if wanted in candidates:
            return candidates[wanted]
        cut = max(wanted.rfind("."), wanted.rfind("["))
        wanted = wanted[:cut] if cut > 0 else ""
    return None
