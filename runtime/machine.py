"""What the CPU is, as benchmark records and reduced-precision manifests name it: model and speed flags.

int8 and fp16 speed depend on instructions a CPU may lack (VNNI integer dot products, AMX tiles, fp16
arithmetic), so every timed figure carries the flags it was measured with. Read from ``/proc/cpuinfo``;
empty where there is none.
"""

from __future__ import annotations

from pathlib import Path

# x86 vector widths, integer dot products, AMX tiles, fp16 conversion and arithmetic; the aarch64 counterparts.
SPEED_FLAGS = ("avx", "avx2", "fma", "f16c", "avx512f", "avx512bw", "avx512vl", "avx512_vnni", "avx_vnni",
               "avx512_bf16", "avx512_fp16", "amx_tile", "amx_int8", "amx_bf16", "asimd", "asimddp", "i8mm", "fphp",
               "asimdhp", "sve")
CPUINFO = Path("/proc/cpuinfo")


def cpu_model() -> str | None:
    try:
        for line in CPUINFO.read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def cpu_flags() -> list[str]:
    """Which of ``SPEED_FLAGS`` the CPU has, in that order."""
    try:
        for line in CPUINFO.read_text().splitlines():
            key = line.split(":", 1)[0].strip().lower()
            if key in ("flags", "features"):
                present = set(line.split(":", 1)[1].split())
                return [f for f in SPEED_FLAGS if f in present]
    except OSError:
        pass
    return []
