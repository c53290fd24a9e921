"""What machine and which versions produced a result (studies, reports, benchmarks)."""

from __future__ import annotations

import os
import platform
from importlib import metadata

PACKAGES = (
    "sephyr",
    "casadi",
    "numpy",
    "scipy",
    "qpsolvers",
    "proxsuite",
    "osqp",
    "clarabel",
    "piqp",
    "daqp",
    "quadprog",
    "pyarrow",
    "coal",
)


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def memory_gib() -> float | None:
    try:
        with open("/proc/meminfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("MemTotal"):
                    return round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return None


def versions() -> dict[str, str]:
    out = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    if "casadi" in out:
        out["ipopt"] = f"bundled with casadi {out['casadi']} (MUMPS)"
    return out


def describe_environment() -> dict:
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "memory_gib": memory_gib(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions(),
    }


def describe_line() -> str:
    env = describe_environment()
    v = ", ".join(f"{k} {val}" for k, val in env["versions"].items() if k != "ipopt")
    return f"{env['cpu']}, {env['cores']} cores, {env['memory_gib']} GiB, Python {env['python']}; {v}"
