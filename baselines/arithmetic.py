"""Pinning torch's CPU arithmetic before torch loads, so SB3 jobs give the same bytes on more CPUs.

Torch's CPU kernels choose their code path by CPU: MKL's (the linear layers' GEMMs) by its
dispatcher, ATen's vectorised kernels by the capability it detects (AVX2 or AVX-512). Both can be
pinned, but only before torch loads (MKL reads ``MKL_CBWR`` when it starts, ATen
``ATEN_CPU_CAPABILITY`` at import):

- ``"default"``: nothing pinned (every study committed before this mode existed ran so);
- ``"avx2"``: ``MKL_CBWR=AVX2`` (MKL's conditional numerical reproducibility: the AVX2 code
  path on any CPU with AVX2) and ``ATEN_CPU_CAPABILITY=avx2``.

What it costs and what it proves is measured in docs/developing.md. MKL documents CNR as
giving the same results across Intel CPUs with the named instruction set; it makes no promise
for other vendors' CPUs, so across an Intel Xeon and an AMD EPYC the committed-results tests
keep their interval check. No torch import here: a study's worker calls `pin_torch_arithmetic`
before its first SB3 job imports torch.
"""

from __future__ import annotations

import os
import sys

TORCH_ARITHMETIC: dict[str, dict[str, str]] = {
    "default": {},
    "avx2": {"MKL_CBWR": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"},
}
"""Mode -> the environment variables it sets before torch loads."""

_PINNED = {"mode": "default"}  # the mode this process pinned (torch reads it once)


def check_mode(mode: str) -> None:
    """A ValueError unless ``mode`` is one of `TORCH_ARITHMETIC`."""
    if mode not in TORCH_ARITHMETIC:
        raise ValueError(f"torch_arithmetic must be one of {', '.join(TORCH_ARITHMETIC)}; got {mode!r}")


def pin_torch_arithmetic(mode: str) -> dict[str, str]:
    """Set ``mode``'s environment variables for torch in this process; return them.

    A RuntimeError where torch is already loaded under another mode (it would not take them).
    """
    check_mode(mode)
    wanted = TORCH_ARITHMETIC[mode]
    if mode == _PINNED["mode"]:
        return dict(wanted)
    if "torch" in sys.modules:
        raise RuntimeError(f"torch_arithmetic {mode!r}: torch is already loaded in this process under "
                           f"{_PINNED['mode']!r} and reads its arithmetic once; run each mode in its own "
                           "process (studies' local and ray backends start fresh workers)")
    for name in {k for m in TORCH_ARITHMETIC.values() for k in m}:
        os.environ.pop(name, None)
    os.environ.update(wanted)
    _PINNED["mode"] = mode
    return dict(wanted)
