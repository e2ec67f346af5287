"""Math whose results are the same bits on every CPU.

These are the only transcendental functions allowed on the recorded or decision path.

numpy picks its float64 kernels for ``exp``, ``log``, ``power``, ``arctan2``, complex ``*`` and
``abs``, ... by CPU feature at run time (AVX-512 SVML loops, AVX2/FMA loops, scalar libm), and they
differ in the last bit; glibc's ``libm`` also picks FMA or SSE2 variants per CPU. A run must be a
function of its config and seed, so code on the recorded or decision path uses only the
operations IEEE 754 rounds exactly everywhere: ``+ - * /``, ``sqrt``, comparisons, ``floor``,
``frexp``/``ldexp`` (exact scaling), integer arithmetic. This module builds what the model needs
from them:

* :func:`exp`, :func:`log`, :func:`power` on Python floats (the school's trust, the DP schedule);
* :func:`exp_array`, :func:`log_array`, :func:`atan2_array`, :func:`sin_cos_array` on float64
  arrays, evaluated by the *same* operation sequence as the scalar forms, so a scalar and an array
  give the same bits for the same input;
* :func:`cmul` and :func:`cabs` for complex arrays (numpy's complex ``*``/``abs`` use FMA loops on
  some CPUs), :func:`hypot_array` (``sqrt(dx*dx + dy*dy)``);
* :func:`standard_normal`: Box-Muller over ``Generator.random`` draws (numpy's ziggurat calls libm).

Accuracy is a few ulp (the tests bound it against :mod:`math`); determinism is exact. The rule, and
how ``.ci/run`` checks it with numpy's dispatch restricted, is in ``docs/xbt-semantics.md`` §10.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import TypeVar

import numpy as np

__all__ = [
    "atan2_array",
    "cabs",
    "cmul",
    "exp",
    "exp_array",
    "hypot_array",
    "log",
    "log_array",
    "power",
    "sin_cos_array",
    "standard_normal",
]

_F = TypeVar("_F", float, np.ndarray)

# ln 2 split so that k * _LN2_HI is exact for |k| < 2**20 (fdlibm's constants).
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_SQRT_HALF = 0.70710678118654752440
_EXP_MAX = 709.782712893383973096  # exp(x) overflows above
_EXP_MIN = -745.133219101941108420  # exp(x) underflows to 0 below

# Taylor coefficients 1/n!, highest first (Horner); |r| <= ln2/2 needs terms up to r**13.
_EXP_COEFFS = tuple(1.0 / math.factorial(n) for n in range(13, -1, -1))
# 2 atanh(s) = 2 s (1 + z/3 + z^2/5 + ...), z = s^2 <= 0.0295: terms up to z**10.
_LOG_COEFFS = tuple(1.0 / (2 * n + 1) for n in range(10, -1, -1))
# atan(t) = t (1 - z/3 + z^2/5 - ...), |t| <= tan(pi/16) after two halvings: terms up to z**11.
_ATAN_COEFFS = tuple((-1.0 if n % 2 else 1.0) / (2 * n + 1) for n in range(11, -1, -1))
# sin/cos on |r| <= pi/4: sin = r (1 - z/3! + ...), cos = 1 - z/2! + ..., terms up to z**9.
_SIN_COEFFS = tuple((-1.0 if n % 2 else 1.0) / math.factorial(2 * n + 1) for n in range(9, -1, -1))
_COS_COEFFS = tuple((-1.0 if n % 2 else 1.0) / math.factorial(2 * n) for n in range(9, -1, -1))

_PI_DIGITS = "3.14159265358979323846264338327950288419716939937510582097494459230781640628"
_PI = Fraction(_PI_DIGITS)


def _split(value: Fraction, bits: int, parts: int) -> tuple[float, ...]:
    """``value`` as ``parts`` floats of ``bits`` significant bits each (the last one rounded)."""
    out = []
    rest = value
    for i in range(parts):
        if i == parts - 1:
            out.append(float(rest))
            break
        exponent = math.frexp(float(rest))[1]
        scale = Fraction(2) ** (bits - exponent)
        head = Fraction(math.floor(rest * scale)) / scale
        out.append(float(head))
        rest -= head
    return tuple(out)


_PI_2 = float(_PI / 2)
_PI_F = float(_PI)
_TWO_PI = float(2 * _PI)
_TWO_OVER_PI = float(2 / _PI)
# pi/2 in three parts of 33 bits: n * part is exact for |n| < 2**20 (Cody-Waite reduction).
_PIO2_1, _PIO2_2, _PIO2_3 = _split(_PI / 2, 33, 3)


def _horner(coeffs: tuple[float, ...], z: _F) -> _F:
    """``sum(c * z**k)`` for coefficients highest power first: one multiply and one add a step."""
    acc = coeffs[0] * z + coeffs[1]
    for c in coeffs[2:]:
        acc = acc * z + c
    return acc


# -- scalars ---------------------------------------------------------------------------------------
def exp(x: float) -> float:
    """``e**x`` for a float, the same bits on every CPU (within 2 ulp of :func:`math.exp`)."""
    x = float(x)
    if x != x:
        return x
    if x > _EXP_MAX:
        return math.inf
    if x < _EXP_MIN:
        return 0.0
    k = math.floor(x * _INV_LN2 + 0.5)
    r = (x - k * _LN2_HI) - k * _LN2_LO
    return math.ldexp(_horner(_EXP_COEFFS, r), k)


def log(x: float) -> float:
    """Natural logarithm of a float, the same bits on every CPU (within 2 ulp of :func:`math.log`).

    ``log(0) = -inf``, ``log(inf) = inf``, ``nan`` for negative or nan arguments (no exception).
    """
    x = float(x)
    if not x > 0.0:
        return -math.inf if x == 0.0 else math.nan
    if x == math.inf:
        return x
    m, e = math.frexp(x)
    if m < _SQRT_HALF:
        m, e = m * 2.0, e - 1
    f = m - 1.0
    s = f / (2.0 + f)
    z = s * s
    return e * _LN2_HI + (2.0 * s * _horner(_LOG_COEFFS, z) + e * _LN2_LO)


def power(x: float, a: float) -> float:
    """``x ** a`` for ``x >= 0`` as ``exp(a * log(x))`` (``0 ** a = 0`` if ``a > 0``)."""
    x, a = float(x), float(a)
    if a == 0.0:
        return 1.0
    if x == 0.0:
        return 0.0 if a > 0 else math.inf
    return exp(a * log(x))


# -- arrays ----------------------------------------------------------------------------------------
def exp_array(x: np.ndarray) -> np.ndarray:
    """:func:`exp` element-wise (the same bits as the scalar form)."""
    x = np.asarray(x, np.float64)
    k = np.floor(x * _INV_LN2 + 0.5)
    np.clip(k, -1100.0, 1100.0, out=k)
    r = (x - k * _LN2_HI) - k * _LN2_LO
    with np.errstate(over="ignore", under="ignore"):
        out = np.ldexp(_horner(_EXP_COEFFS, r), k.astype(np.int32))
    out = np.where(x > _EXP_MAX, np.inf, out)
    out = np.where(x < _EXP_MIN, 0.0, out)
    return np.where(np.isnan(x), x, out)


def log_array(x: np.ndarray) -> np.ndarray:
    """:func:`log` element-wise (the same bits as the scalar form)."""
    x = np.asarray(x, np.float64)
    ok = (x > 0.0) & (x < np.inf)
    m, e = np.frexp(np.where(ok, x, 1.0))
    low = m < _SQRT_HALF
    m = np.where(low, m * 2.0, m)
    e = (e - low).astype(np.float64)
    f = m - 1.0
    s = f / (2.0 + f)
    z = s * s
    out = e * _LN2_HI + (2.0 * s * _horner(_LOG_COEFFS, z) + e * _LN2_LO)
    out = np.where(x == 0.0, -np.inf, np.where(x == np.inf, np.inf, out))
    return np.where((x < 0.0) | np.isnan(x), np.nan, out)


def atan2_array(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``arctan2(y, x)`` element-wise in ``[-pi, pi]`` (within a few ulp of :func:`math.atan2`)."""
    y = np.asarray(y, np.float64)
    x = np.asarray(x, np.float64)
    ay, ax = np.abs(y), np.abs(x)
    steep = ay > ax
    num, den = np.where(steep, ax, ay), np.where(steep, ay, ax)
    t = num / np.where(den > 0.0, den, 1.0)  # in [0, 1]
    t = t / (1.0 + np.sqrt(1.0 + t * t))  # atan(t) = 2 atan(t / (1 + sqrt(1 + t^2)))
    t = t / (1.0 + np.sqrt(1.0 + t * t))
    a = 4.0 * (t * _horner(_ATAN_COEFFS, t * t))
    a = np.where(steep, _PI_2 - a, a)
    a = np.where(np.signbit(x), _PI_F - a, a)
    return np.where(np.signbit(y), -a, a)


def sin_cos_array(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(sin(x), cos(x))`` element-wise for ``|x| < 2**19 pi`` (Cody-Waite reduction by pi/2)."""
    x = np.asarray(x, np.float64)
    n = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    z = r * r
    s = r * _horner(_SIN_COEFFS, z)
    c = _horner(_COS_COEFFS, z)
    q = n.astype(np.int64) & 3
    sin = np.where(q == 0, s, np.where(q == 1, c, np.where(q == 2, -s, -c)))
    cos = np.where(q == 0, c, np.where(q == 1, -s, np.where(q == 2, -c, s)))
    return sin, cos


def hypot_array(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """``sqrt(dx*dx + dy*dy)`` (exactly rounded for integer coordinates; no overflow guard)."""
    return np.sqrt(dx * dx + dy * dy)


def cmul(a: np.ndarray, b: np.ndarray | complex) -> np.ndarray:
    """Complex product with plain float64 multiplies and adds (never a fused multiply-add).

    Complex times *real* needs no helper: the real factor's imaginary part is exactly 0, so every
    numpy loop rounds it alike.
    """
    a = np.asarray(a, np.complex128)
    b = np.asarray(b, np.complex128)
    ar, ai, br, bi = a.real, a.imag, b.real, b.imag
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), np.complex128)
    out.real = ar * br - ai * bi
    out.imag = ar * bi + ai * br
    return out


def cabs(z: np.ndarray) -> np.ndarray:
    """``|z|`` of complex numbers as ``sqrt(re*re + im*im)`` (no overflow guard: positions)."""
    z = np.asarray(z, np.complex128)
    return np.sqrt(z.real * z.real + z.imag * z.imag)


def standard_normal(rng: np.random.Generator, size: int) -> np.ndarray:
    """``size`` standard normal draws (Box-Muller over ``2 * size`` uniform draws of ``rng``)."""
    u = rng.random((2, int(size)))
    radius = np.sqrt(-2.0 * log_array(1.0 - u[0]))
    sin, _ = sin_cos_array(_TWO_PI * u[1])
    return radius * sin
