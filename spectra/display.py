"""Display mapping: scene-linear RGB → 8-bit display code values.

Every mapping starts by multiplying by ``exposure``. Then:

``srgb``   the sRGB encoding (IEC 61966-2-1 piecewise curve) of the value clipped to [0, 1]:
           colour-science's ``cctf_encoding(v, function="sRGB")`` written out with the same
           numpy operations (:func:`srgb_encoding`), so that the PNG path does not import
           colour-science; tests/test_table_cache.py checks the two agree bit for bit.
``gamma``  ``v ** (1 / gamma)`` of the value clipped to [0, 1] (a plain power law; 2.2 by
           default).
``linear`` the clipped value itself.
``log``    the logarithmic 256-level mapping: levels ``I_j = I_1 · r^(j-1)`` for j = 1..255
           with ``r = I_1^(-1/254)`` so that ``I_255 = 1``. A value I gets the level j with
           ``I_j <= I < I_(j+1)`` (255 for I >= 1) and level 0 when ``I < I_1`` (so 0 and
           negative values are black). ``I_1`` defaults to 1/200, a 200:1 display range like
           that of the CRTs the mapping was designed for (Foley, van Dam et al., *Computer
           Graphics: Principles and Practice*, 2nd ed., §13.1.1).

Clipping (stated because it changes colours): each channel is clipped independently, so an
out-of-gamut colour (a negative linear sRGB channel) has that channel set to 0 and an
over-exposed one saturates per channel, shifting its hue towards the primaries. Scene-linear
outputs (EXR) are never clipped. :func:`clip_counts` tells how many pixels were affected.

Code values are ``round(255 · v)`` for the first three mappings (so encoded 1.0 → 255 and
0.5 → 128). For ``srgb`` they are looked up rather than computed (:func:`srgb_code_bins`):
the same codes, four times faster than the power.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .errors import SpectrumError
from .table_cache import cached

DISPLAY_MAPPINGS = ("srgb", "gamma", "linear", "log")
"""Names accepted by :func:`display_map`."""

DEFAULT_GAMMA = 2.2
DEFAULT_LOG_MIN = 1.0 / 200.0
"""Default ``I_1`` of the log mapping (a 200:1 display range)."""

_LEVEL_TOLERANCE = 1e-9  # in units of levels: I_1·r^k computed in floating point is "level k+1"


def log_levels(log_min: float = DEFAULT_LOG_MIN) -> np.ndarray:
    """The 255 intensities ``I_j = I_1·r^(j-1)``, j = 1..255, of the log mapping: ``(255,)``."""
    r = log_min ** (-1.0 / 254.0)
    return log_min * r ** np.arange(255)


def encode_log(values: np.ndarray, log_min: float = DEFAULT_LOG_MIN) -> np.ndarray:
    """Linear intensities → log-mapping levels 0..255 (uint8); see the module docstring."""
    if not (math.isfinite(log_min) and 0.0 < log_min < 1.0):
        raise SpectrumError(f"log mapping I_1 must be within (0, 1), got {log_min!r}")
    v = np.asarray(values, dtype=np.float64)
    ln_r = -math.log(log_min) / 254.0
    with np.errstate(divide="ignore", invalid="ignore"):
        steps = np.log(np.maximum(v, np.finfo(np.float64).tiny) / log_min) / ln_r
    level = np.floor(steps + _LEVEL_TOLERANCE) + 1.0
    level = np.where((steps < -_LEVEL_TOLERANCE) | np.isnan(steps), 0.0, level)  # NaN -> black
    return np.clip(level, 0, 255).astype(np.uint8)


def srgb_encoding(linear: np.ndarray) -> np.ndarray:
    """The sRGB encoding of linear values (float64, any shape): ``12.92·L`` for L <= 0.0031308,
    else ``1.055·L^(1/2.4) − 0.055`` (IEC 61966-2-1). These are the operations of
    colour-science's ``eotf_inverse_sRGB`` (its ``spow``, sign(L)·|L|^p, included), in the
    same order, so the result is the same to the bit."""
    L = np.asarray(linear, dtype=np.float64)
    return np.where(L <= 0.0031308, L * 12.92, 1.055 * (np.sign(L) * np.abs(L) ** (1 / 2.4)) - 0.055)


def encode(values: np.ndarray, method: str = "srgb", *, gamma: float = DEFAULT_GAMMA,
           log_min: float = DEFAULT_LOG_MIN) -> np.ndarray:
    """Encode exposed linear values with ``method``; float in [0, 1] (uint8 levels for log)."""
    v = np.asarray(values, dtype=np.float64)
    if method == "log":
        return encode_log(v, log_min)
    clipped = _clipped(v)
    if method == "srgb":
        return srgb_encoding(clipped)
    if method == "gamma":
        if not (math.isfinite(gamma) and gamma > 0):
            raise SpectrumError(f"display gamma must be a number > 0, got {gamma!r}")
        return clipped ** (1.0 / gamma)
    if method == "linear":
        return clipped
    raise SpectrumError(f"unknown display mapping {method!r}; known: {', '.join(DISPLAY_MAPPINGS)}")


def _clipped(v: np.ndarray) -> np.ndarray:
    """``v`` (float64) clipped to [0, 1], NaN → 0 (+inf → 1, −inf → 0)."""
    return np.clip(np.nan_to_num(v, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)


SRGB_BINS = 4096
"""Bins of [0, 1] of the sRGB code table (:func:`srgb_code_bins`): 1/4096 is narrower than
the narrowest code (1/(255 · 12.92) = 3.0e-4 wide, on the curve's linear part)."""


@functools.lru_cache(maxsize=1)
def srgb_code_bins() -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`build_srgb_code_bins`' table, from the table cache (:mod:`spectra.table_cache`,
    whose key digests this package's source) when it holds it: built, it takes 10–13 ms of
    a process, more than the lookup saves on a 640×480 image."""
    return cached("srgb code bins", (SRGB_BINS,), build_srgb_code_bins)


def build_srgb_code_bins() -> tuple[np.ndarray, np.ndarray] | None:
    """The 8-bit sRGB code ``round(255 · srgb_encoding(v))`` of a clipped value v in [0, 1]
    as a table lookup: ``(start_code, step)``, (SRGB_BINS + 1,) each, for the bins
    [i / SRGB_BINS, (i + 1) / SRGB_BINS): the code at the bin's start, and the value in the
    bin where the code goes up by one (+inf where it does not); the code of v is
    ``start_code[i] + (v >= step[i])`` with i = ⌊v · SRGB_BINS⌋.

    Built from the formula itself: the smallest float64 of each code 1–255 by bisection over
    the bit patterns of [1e-6, 1] (1e-6 has code 0; the codes do not decrease with v), so
    that the lookup gives the formula's code for every value. The table is checked against
    the formula at every code's step and the 64 floats either side of it, at every bin edge
    and 4 floats either side, and at 8192 spread values; None if any differs or a bin would
    hold two steps (:func:`display_map` then evaluates the formula)."""
    def code(v):
        return np.round(srgb_encoding(v) * 255.0)

    target = np.arange(1.0, 256.0)
    # bits of 1e-6 (code 0, below every code's step; the powers of subnormals are slow)
    lo = np.full(255, np.float64(1e-6).view(np.int64))
    hi = np.full(255, np.float64(1.0).view(np.int64))  # the bits of 1.0, code 255
    while np.any(hi - lo > 1):
        mid = (lo + hi) // 2
        up = code(mid.view(np.float64)) >= target
        hi = np.where(up, mid, hi)
        lo = np.where(up, lo, mid)
    steps = hi.view(np.float64)
    edges = np.arange(SRGB_BINS + 1) / SRGB_BINS
    start_code = code(edges)
    bin_of_step = np.floor(steps * SRGB_BINS).astype(np.int64)
    inside = steps > edges[bin_of_step]  # a step on an edge is in start_code already
    if np.any(np.diff(steps) <= 0) or np.any(np.bincount(bin_of_step[inside],
                                                           minlength=SRGB_BINS + 1) > 1):
        return None
    step = np.full(SRGB_BINS + 1, np.inf)
    step[bin_of_step[inside]] = steps[inside]
    table = (start_code.astype(np.uint8), step)
    near = np.concatenate([_floats_around(steps, 64), _floats_around(edges, 4),
                           np.linspace(0.0, 1.0, 8192)])
    if not np.array_equal(srgb_codes(near, table), code(near)):
        return None
    return table


def _floats_around(values: np.ndarray, n: int) -> np.ndarray:
    """The floats of [0, 1] within ``n`` representable floats of each of ``values``."""
    bits = values.view(np.int64)[:, None] + np.arange(-n, n + 1)
    around = bits.reshape(-1).view(np.float64)
    return around[(around >= 0.0) & (around <= 1.0)]


def srgb_codes(clipped: np.ndarray, table: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """uint8 sRGB codes of values in [0, 1] (no NaN) from :func:`srgb_code_bins`' table."""
    start_code, step = table
    i = (clipped * SRGB_BINS).astype(np.intp)  # exact (a power of 2), then ⌊·⌋ for v ≥ 0
    return start_code[i] + (clipped >= step[i])


_BLOCK = 1 << 16
"""Values :func:`display_map` maps at a time: its float64 temporaries (0.5 MiB each) stay in
the cache and their memory is reused, where whole-image ones (7 MiB each at 640×480) cost
their page faults again for every temporary."""


def display_map(rgb: np.ndarray, method: str = "srgb", *, exposure: float = 1.0,
                gamma: float = DEFAULT_GAMMA, log_min: float = DEFAULT_LOG_MIN) -> np.ndarray:
    """Scene-linear RGB ``(..., 3)`` (or any shape) → 8-bit code values of the same shape.

    Every value is mapped on its own (element-wise operations only), in blocks of
    :data:`_BLOCK` values, so the result is that of mapping the whole array at once."""
    if not (math.isfinite(exposure) and exposure >= 0):
        raise SpectrumError(f"exposure must be a finite number >= 0, got {exposure!r}")
    values = np.asarray(rgb)
    flat = values.reshape(-1)
    out = np.empty(flat.shape, dtype=np.uint8)
    table = srgb_code_bins() if method == "srgb" else None
    for start in range(0, max(flat.size, 1), _BLOCK):  # an empty array still checks method
        exposed = np.asarray(flat[start:start + _BLOCK], dtype=np.float64) * exposure
        if table is not None:
            out[start:start + _BLOCK] = srgb_codes(_clipped(exposed), table)
            continue
        coded = encode(exposed, method, gamma=gamma, log_min=log_min)
        out[start:start + _BLOCK] = coded if method == "log" else np.round(coded * 255.0)
    return out.reshape(values.shape)


def clip_counts(rgb: np.ndarray, *, exposure: float = 1.0) -> dict[str, int]:
    """How many pixels of ``(..., 3)`` linear RGB the display mapping clips.

    ``{"negative": pixels with a channel < 0 (out of gamut), "over": pixels with a channel > 1
    after exposure}``.
    """
    values = np.asarray(rgb)
    # a channel at a time over (pixels, channels) views: np.any over a last axis of 3 took
    # 80 ms of a 1080p frame's PNG write, these 10 ms; x · 1.0 is x, so exposure 1 is skipped
    if values.shape[-1] == 0:  # no channel is out (and (-1, 0) is no shape to reshape to)
        return {"negative": 0, "over": 0}
    with np.errstate(invalid="ignore"):  # inf · 0 is NaN, which is neither < 0 nor > 1
        exposed = values if exposure == 1.0 else values * exposure
    channels = exposed.reshape(-1, exposed.shape[-1])
    negative, over = channels[:, 0] < 0, channels[:, 0] > 1
    for c in range(1, channels.shape[1]):
        negative |= channels[:, c] < 0
        over |= channels[:, c] > 1
    return {"negative": int(np.count_nonzero(negative)), "over": int(np.count_nonzero(over))}
