"""Which numeric kernels compute, the same on every x86-64 machine: pinned before the libraries load.

NumPy, both OpenBLAS copies (numpy's and scipy's), torch's ATen and its MKL each pick SIMD kernels for the
processor when they load. On an AVX-512 machine they pick other kernels than on an AVX2 one; the last bits
differ, and training grows those bits into other artefacts (measured: four fingerprints and a behavioural
test of the table-tennis study flipped on an AMD EPYC with AVX-512). ``PIN`` asks every library for its
AVX2 level, which every x86-64 processor of the last decade has, and which made the committed results.

The variables are read when a library loads, so they must be in the environment before it loads:
``import flair_lib`` sets them (``pin_environment``, before it imports numpy), the Makefile exports them
(``python flair_lib/base/numerics.py --make``), and child processes inherit them. ``check`` reads the
kernels actually loaded and refuses a run whose kernels are not the ones asked for (for example a session
that imported numpy before ``flair_lib``). ``FLAIR_NUMERICS=native`` opts out: every library runs its own
choice at full speed, and what such a run writes says so. A variable of ``PIN`` already set in the
environment is kept (the numerics are then ``custom``, and say so too).

This module imports only the standard library at its top, so that it can run before numpy loads.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Mapping, MutableMapping

VARIABLE = "FLAIR_NUMERICS"  # pinned (default) | native
MODES = ("pinned", "native")

# Each library's AVX2 level. numpy 2.4 dispatches to X86_V3 (AVX2), X86_V4, AVX512_ICL and AVX512_SPR;
# naming the three above X86_V3 leaves X86_V3 (a name numpy does not dispatch on only warns, silently).
# MKL_ENABLE_INSTRUCTIONS caps the MKL inside torch (its matrix products are MKL's SGEMM) at AVX2, as an
# Intel AVX-512 processor would otherwise not be; on our AMD machine its bits equal MKL's default. Not
# MKL_CBWR=AVX2: MKL's reproducibility mode runs other algorithms and changed a tiny IP expert's weights.
# ONEDNN_MAX_CPU_ISA caps oneDNN (torch's convolutions; our MLPs do not use it).
PIN: dict[str, str] = {
    "OPENBLAS_CORETYPE": "Haswell",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4,AVX512_ICL,AVX512_SPR",
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
# numpy's dispatch targets at or below the pinned level (older numpy names included)
NUMPY_ALLOWED = frozenset({"SSE", "SSE2", "SSE3", "SSSE3", "SSE41", "POPCNT", "SSE42", "AVX", "F16C", "FMA3",
                           "AVX2", "X86_V2", "X86_V3"})


class NumericsError(RuntimeError):
    """The kernels a library loaded are not the ones the environment asks for."""


def mode(env: Mapping[str, str] = os.environ) -> str:
    """``pinned``, ``native`` or ``custom`` (a variable of ``PIN`` set to another value)."""
    raw = env.get(VARIABLE, "pinned")
    if raw not in MODES:
        raise ValueError(f"environment variable {VARIABLE}: expected one of {', '.join(MODES)}, got {raw!r}")
    if raw == "native":
        return "native"
    return "pinned" if all(env.get(k) == v for k, v in PIN.items()) else "custom"


def pin_environment(env: MutableMapping[str, str] = os.environ) -> str:
    """Put ``PIN`` into ``env`` where a variable is unset (unless ``FLAIR_NUMERICS=native``); the mode."""
    if env.get(VARIABLE, "pinned") != "native":
        for k, v in PIN.items():
            env.setdefault(k, v)
    return mode(env)


def pinned_env(env: Mapping[str, str] = os.environ) -> dict[str, str]:
    """The variables a child process needs to compute as this one asks (its ``PIN`` values and the mode)."""
    out = {k: env[k] for k in PIN if k in env}
    if VARIABLE in env:
        out[VARIABLE] = env[VARIABLE]
    return out


def key_material(env: Mapping[str, str] = os.environ) -> dict:
    """What a cache key adds for this process's numerics: nothing when pinned (so keys stay as they
    were), else the mode and the variables (a native or custom run never reuses a pinned artefact)."""
    m = mode(env)
    return {} if m == "pinned" else {"numerics": {"mode": m, **pinned_env(env)}}


@functools.cache
def loaded() -> dict:
    """The kernels this process runs: each OpenBLAS's architecture, torch's CPU capability, numpy's
    enabled dispatch targets. Loads numpy, scipy.linalg and torch if they are not loaded yet, so the
    answer cannot change afterwards: computed once a process (every results file and cache entry asks)."""
    import numpy as np
    import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS loads with its linalg)
    import torch
    from numpy._core import _multiarray_umath as umath
    from threadpoolctl import threadpool_info

    blas = [{"library": os.path.basename(i.get("filepath", "")), "architecture": i.get("architecture"),
             "version": i.get("version")} for i in threadpool_info() if i.get("internal_api") == "openblas"]
    dispatch = list(getattr(umath, "__cpu_dispatch__", []))
    features = getattr(umath, "__cpu_features__", {})
    return {
        "openblas": sorted(blas, key=lambda b: b["library"]),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "numpy_dispatch": [d for d in dispatch if features.get(d)],
        "numpy_baseline": list(getattr(umath, "__cpu_baseline__", [])),
        "numpy": np.__version__,
    }


def problems(kernels: Mapping, env: Mapping[str, str] = os.environ) -> list[str]:
    """One line for each library whose loaded ``kernels`` are not what ``env`` asks for (none: fine)."""
    m = mode(env)
    if m == "native":
        return []
    out = []
    want = env.get("OPENBLAS_CORETYPE")
    for b in kernels["openblas"]:
        if want and (b["architecture"] or "").lower() != want.lower():
            out.append(f"OpenBLAS ({b['library']}) runs {b['architecture']} kernels, not OPENBLAS_CORETYPE={want}")
    want = env.get("ATEN_CPU_CAPABILITY")
    got = kernels["torch_cpu_capability"]
    if want and got.lower() != want.lower():
        out.append(f"torch runs {got} kernels, not ATEN_CPU_CAPABILITY={want}")
    off = {f.strip() for f in env.get("NPY_DISABLE_CPU_FEATURES", "").replace(",", " ").split()}
    bad = [d for d in kernels["numpy_dispatch"] if d in off or (m == "pinned" and d not in NUMPY_ALLOWED)]
    if bad:
        out.append(f"numpy runs {', '.join(bad)} kernels, which NPY_DISABLE_CPU_FEATURES="
                   f"{env.get('NPY_DISABLE_CPU_FEATURES', '')} should turn off")
    return out


@functools.cache
def check() -> dict:
    """Refuse (``NumericsError``, one line) when a loaded library runs other kernels than the environment
    asks for; otherwise the record of ``numerics_record``. Once a process: kernels do not change."""
    rec = numerics_record()
    bad = problems(rec["kernels"])
    if bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        if rec["mode"] == "custom":
            why = "the library did not take the variable (no such kernel in this build or on this processor?)"
        else:
            fix = " ".join(f"{k}={v}" for k, v in PIN.items())
            why = (f"a library loaded before flair_lib pinned its kernels; start Python with {fix} in the "
                   "environment (make and the flair command do)")
        raise NumericsError(f"{bad[0]}{more}: {why}, or set {VARIABLE}=native to run unpinned (results then say so)")
    return rec


def numerics_record() -> dict:
    """What a results file or cache entry records of its numerics: mode, the variables, the processor,
    the kernels in use and the numeric libraries' versions."""
    from importlib import metadata

    def version(name: str) -> str | None:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None

    return {
        "mode": mode(),
        "variables": {k: os.environ.get(k) for k in PIN},
        "cpu": cpu(),
        "kernels": loaded(),
        "versions": {n: version(n) for n in ("numpy", "scipy", "torch", "mujoco", "box2d", "numba", "threadpoolctl")},
    }


def cpu() -> dict:
    """The processor's model and its widest x86 SIMD level (Linux; ``None`` where unreadable)."""
    model, flags = None, set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and model is None:
                    model = value.strip()
                elif key.strip() == "flags" and not flags:
                    flags = set(value.split())
    except OSError:
        pass
    level = next((lvl for lvl, flag in (("AVX-512", "avx512f"), ("AVX2", "avx2"), ("AVX", "avx"), ("SSE4.2", "sse4_2"))
                  if flag in flags), None)
    return {"model": model, "simd": level}


def describe(rec: Mapping) -> str:
    """A results file's numerics in a few words: ``pinned (AVX2 kernels)``, ``native (AVX512 kernels)``."""
    m = rec.get("mode", "pinned")
    torch_level = (rec.get("kernels") or {}).get("torch_cpu_capability")
    return f"{m} ({torch_level} kernels)" if torch_level else m


def write_report(path: str) -> None:
    """Write this process's mode, variables and loaded kernels to ``path`` as JSON (the process-kind test
    runs it as a task; ``flair numerics --json`` prints the same)."""
    import json

    with open(path, "w") as f:
        json.dump({"mode": mode(), "variables": pinned_env(), "kernels": loaded(), "pid": os.getpid()}, f)


def main(argv: list[str]) -> int:
    """``--make``: the pin as ``NAME=value`` words for the Makefile's ``export`` (nothing when native)."""
    if argv == ["--make"]:
        env = dict(os.environ)
        pin_environment(env)
        print(" ".join(f"{k}={env[k]}" for k in PIN if k in env))
        return 0
    print("usage: python flair_lib/base/numerics.py --make", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
