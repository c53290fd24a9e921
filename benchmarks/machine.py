"""A one-paragraph description of the machine and the library versions."""

from __future__ import annotations

import os
import platform
from importlib import metadata


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def versions(names=("sephyr", "casadi", "numpy", "scipy", "qpsolvers", "proxsuite", "osqp", "clarabel", "piqp", "daqp", "quadprog", "coal")) -> dict[str, str]:
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def describe() -> str:
    v = ", ".join(f"{k} {val}" for k, val in versions().items())
    return f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}; {v}"
