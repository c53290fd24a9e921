"""The option reference, generated from the schemas (docs and ``sephyr plugins --options``)."""

from __future__ import annotations

import math

from .config import CERTIFY_OPTIONS, FILTER_OPTIONS, HYPERPLANE_SLOTS, MPC_OPTIONS, PLUGIN_SECTIONS
from .interfaces import KINDS
from .manager import PluginManager
from .options import Option

BEGIN = "<!-- BEGIN GENERATED REFERENCE (sephyr plugins --options) -->"
END = "<!-- END GENERATED REFERENCE -->"


def _default(option: Option) -> str:
    if option.required:
        return "**required**"
    value = option.default
    if isinstance(value, float) and math.isinf(value):
        return "`inf`"
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if value == {}:
        return "`{}`"
    if value == []:
        return "`[]`"
    return f"`{value}`"


def _table(rows: list[tuple[str, Option]]) -> list[str]:
    if not rows:
        return ["(no options)", ""]
    out = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for key, opt in rows:
        cells = [f"`{key}`", opt.describe_type(), _default(opt), opt.doc]
        out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    out.append("")
    return out


def _plugin_tables(
    plugins: PluginManager, kind: str, selector: str, prefix: str, distribution: str | None
) -> list[str]:
    """One heading, summary and option table per registered plugin of ``kind``."""
    lines: list[str] = []
    registry = plugins.registry(kind)
    for name, cls in registry:
        if distribution and registry.provider(name).split(" ")[0] != distribution:
            continue
        lines += [f'#### {selector} = "{name}"', "", cls.summary or "", ""]
        lines.extend(_table([(f"{prefix}.{k}", o) for k, o in cls.options.items()]))
    return lines


def config_reference(plugins: PluginManager | None = None, distribution: str | None = None) -> str:
    """Markdown tables of every config key: core sections and every registered plugin.

    ``distribution`` restricts the plugins to one providing distribution (the
    docs show sephyr's own).
    """
    plugins = plugins or PluginManager(blocked=[])
    lines = [BEGIN, ""]
    slots = {"hyperplanes." + slot: ("hyperplane", "backend", default) for slot, default in HYPERPLANE_SLOTS.items()}
    sections = {**PLUGIN_SECTIONS, **slots}
    for section, (kind, selector, default) in sections.items():
        if section == "hyperplanes.collision_free":
            continue  # documented together with in_collision
        title = (
            "hyperplanes.in_collision / hyperplanes.collision_free" if section.startswith("hyperplanes") else section
        )
        lines.append(f"### `[{title}]`")
        lines.append("")
        if section.startswith("hyperplanes"):
            defaults = ", ".join(f'{slot} `"{name}"`' for slot, name in HYPERPLANE_SLOTS.items())
            lines.append(
                f"`backend` picks the {kind} plugin (defaults: {defaults}; in_collision must accept penetrating "
                "shapes)."
            )
        else:
            dflt = f'`"{default}"`' if default else "required"
            lines.append(f"`{selector}` picks the {kind.replace('_', ' ')} plugin (default {dflt}).")
        lines.append("")
        prefix = "hyperplanes.*" if section.startswith("hyperplanes") else section
        lines.extend(_plugin_tables(plugins, kind, selector, prefix, distribution))
    lines.append("### `[executor]` (study files)")
    lines.append("")
    lines.append(
        '`name` picks where a study\'s cases run (default `"local"`); '
        "`sephyr study --executor/--workers/--scheduler` override it."
    )
    lines.append("")
    lines.extend(_plugin_tables(plugins, "executor", "name", "executor", distribution))
    lines.append("### `[filters]`")
    lines.append("")
    lines.extend(_table([(f"filters.{k}", o) for k, o in FILTER_OPTIONS.items()]))
    lines.append("### `[certify]`")
    lines.append("")
    lines.extend(_table([(f"certify.{k}", o) for k, o in CERTIFY_OPTIONS.items()]))
    lines.append("### `[mpc]` (read by `sephyr mpc` only: docs/moving.md)")
    lines.append("")
    lines.extend(_table([(f"mpc.{k}", o) for k, o in MPC_OPTIONS.items()]))
    lines.append(END)
    return "\n".join(lines) + "\n"


assert set(KINDS) >= {k for k, _, _ in PLUGIN_SECTIONS.values()}
