"""Restricted CPU dispatch: run the same code on the numpy and libm code paths of lesser CPUs.

numpy chooses its SIMD kernels at import time from the CPU's features, and glibc's libm chooses
FMA or SSE2 variants; ``NPY_DISABLE_CPU_FEATURES`` and ``GLIBC_TUNABLES=glibc.cpu.hwcaps=...``
switch those choices off. A recording must be the same bits under every variant (the rule in
``docs/xbt-semantics.md`` §10), so ``.ci/run`` runs the fixture and engine tests once more per
variant this machine can emulate:

* ``no-avx512``: numpy's AVX-512 targets off (what a machine with AVX2 but no AVX-512 runs);
* ``no-avx2``: numpy's AVX2/FMA3 (x86-64-v3) and AVX-512 targets off, and glibc's AVX/AVX2/FMA
  libm variants off (the SSE2 baseline).

A variant is listed only if this machine has something for it to switch off. Use from a shell::

    python -m edlc.testing.dispatch            # the variant names, one a line
    python -m edlc.testing.dispatch no-avx512  # its environment, as NAME=VALUE words for `env`
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

__all__ = ["DispatchVariant", "active_targets", "variants"]

# numpy >= 2.4 names its x86 dispatch targets by micro-architecture level; older numpy by feature.
_AVX512 = (
    "X86_V4",
    "AVX512_SKX",
    "AVX512_CLX",
    "AVX512_CNL",
    "AVX512_ICL",
    "AVX512_SPR",
    "AVX512F",
    "AVX512CD",
    "AVX512_KNL",
    "AVX512_KNM",
)
_AVX2 = ("X86_V3", "AVX2", "FMA3", "F16C", "AVX")
_GLIBC_OFF = "glibc.cpu.hwcaps=-AVX,-AVX2,-FMA,-FMA4,-AVX512F,-AVX512VL,-AVX512BW,-AVX512DQ"


@dataclass(frozen=True)
class DispatchVariant:
    """A named restriction: the environment to set and the numpy targets it must switch off."""

    name: str
    env: dict[str, str]
    disabled: tuple[str, ...] = field(default=())

    def env_words(self) -> str:
        """The environment as ``NAME=VALUE`` words (quoted where needed) for ``env``."""
        return " ".join(f"{k}={v.replace(' ', ',')}" for k, v in self.env.items())


def active_targets() -> list[str]:
    """Numpy's dispatch targets that this process's CPU (as numpy sees it now) supports."""
    import importlib

    # numpy's stubs do not declare this private module; it has the CPU feature tables.
    umath = importlib.import_module("numpy._core._multiarray_umath")
    features = umath.__cpu_features__
    return [t for t in umath.__cpu_dispatch__ if features.get(t, False)]


def variants() -> list[DispatchVariant]:
    """The restricted-dispatch variants this machine can run (empty on a machine without AVX2)."""
    active = active_targets()
    avx512 = tuple(t for t in active if t in _AVX512)
    avx2 = tuple(t for t in active if t in _AVX2)
    out = []
    if avx512:
        out.append(
            DispatchVariant("no-avx512", {"NPY_DISABLE_CPU_FEATURES": " ".join(avx512)}, avx512)
        )
    if avx2 or avx512:
        off = avx2 + avx512
        out.append(
            DispatchVariant(
                "no-avx2",
                {"NPY_DISABLE_CPU_FEATURES": " ".join(off), "GLIBC_TUNABLES": _GLIBC_OFF},
                off,
            )
        )
    return out


def main(argv: list[str]) -> int:
    """Print the variant names, or one variant's environment words."""
    found = {v.name: v for v in variants()}
    if not argv:
        print("\n".join(found))
        return 0
    if argv[0] not in found:
        print(
            f"error: no dispatch variant {argv[0]!r} on this machine (have: "
            f"{', '.join(found) or 'none'})",
            file=sys.stderr,
        )
        return 1
    print(found[argv[0]].env_words())
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
