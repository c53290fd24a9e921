"""Regenerate docs/configuration.md from the plugin schemas: python docs/generate_reference.py"""

from pathlib import Path

from sephyr.option_reference import config_reference

head = """# Configuration reference

A config is a TOML file (or a dict of the same shape) with these sections;
every section is optional except `[robot]` and the keys a plugin marks
required. `sephyr check CONFIG.toml` prints the resolved config. Values can be
overridden on the command line with `--set section.key=value` (TOML syntax).

Each plugin section names its plugin (`name`, or `backend` for backends); the
remaining keys are that plugin's options, listed below. Unknown keys, wrong
types, out-of-range values, NaN and (except where a key accepts `inf`)
infinities are rejected with the key path, the TOML line, the value and what
is accepted.

The tables below are generated from the plugins' option schemas
(`sephyr plugins --options`); a test keeps them in sync.

"""
open(Path(__file__).with_name("configuration.md"), "w", encoding="utf-8").write(
    head + config_reference(distribution="sephyr")
)
