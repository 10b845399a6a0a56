"""The machine a benchmark runs on: CPU, load, peak resident memory."""

from __future__ import annotations

import os
import platform
import time
from importlib import metadata
from pathlib import Path


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_header() -> list[str]:
    """Lines describing the machine and how busy it is now."""
    load = os.getloadavg()
    cores = os.cpu_count() or 1
    return [
        f"machine: {cpu_model()}, {cores} logical cores; Python {platform.python_version()}, onnxruntime {_version('onnxruntime')}, "
        f"torch {_version('torch')}",
        f"load average (1, 5, 15 min): {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} on {cores} cores"
        + ("  ** BUSY: other processes compete for the CPU, figures are pessimistic **" if load[0] > 0.5 * cores else ""),
        f"date: {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
    ]


def _version(package: str) -> str:
    """Installed version of ``package`` (without importing it), or "not installed"."""
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark of this process (Linux ``clear_refs``); False if not possible."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def peak_rss_mb() -> float:
    """Peak resident memory of this process (MiB) since the last reset."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
