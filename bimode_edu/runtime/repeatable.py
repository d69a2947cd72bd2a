"""Arithmetic that rounds the same on every x86-64 CPU, for everything a demonstration depends on.

numpy hands matrix products, ``np.linalg``, ``np.convolve`` and ``np.polyfit`` to OpenBLAS, which
picks its kernels per CPU when it loads (``OPENBLAS_CORETYPE`` forces another CPU's choice), and
it runs ``np.power``, ``np.exp``, ``np.log1p`` and ``np.arctan2`` through SIMD loops chosen per CPU
(``NPY_DISABLE_CPU_FEATURES`` removes a level). Each choice rounds the last bit differently, and
the closed loop of the simulation carries one bit into every later sample: the same recipe gave
other demonstrations on another CPU (the engineering notes, "The demonstrations on every CPU").

The functions here use only what rounds the same everywhere: IEEE elementwise ``+ - * /`` and
``sqrt`` (exactly rounded by the standard), sums in a fixed order, and ``np.einsum`` (numpy's own
loops, compiled once for the baseline instruction set, measured identical under every
``OPENBLAS_CORETYPE`` and ``NPY_DISABLE_CPU_FEATURES`` level). They serve small problems (a 4 x 4
solve, a 64 x 6 fit, a 121-tap filter) where speed does not matter; the 1 kHz loop uses
``np.einsum`` directly.
"""

from __future__ import annotations

import math
import platform

import numpy as np


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for 1-D or 2-D operands (and stacks of them), summed by numpy's einsum loops
    instead of BLAS."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:
        return np.einsum("i,i->", a, b)
    if b.ndim == 1:
        return np.einsum("...ij,j->...i", a, b)
    if a.ndim == 1:
        return np.einsum("j,...jk->...k", a, b)
    return np.einsum("...ij,...jk->...ik", a, b)


def norm(v: np.ndarray) -> float:
    """Euclidean length of a vector (its squares summed with ``math.fsum``: exactly rounded)."""
    v = np.asarray(v, dtype=float).ravel()
    return math.sqrt(math.fsum((v * v).tolist()))


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``a @ x = b`` for a small square ``a`` (n, n): Gaussian elimination with partial
    pivoting, row by row in elementwise operations. ``b``: (n,) or (n, m)."""
    m = np.array(a, dtype=float)
    x = np.array(b, dtype=float)
    n = len(m)
    if m.shape != (n, n) or x.shape[0] != n:
        raise ValueError(f"solve: a {m.shape} and b {x.shape}: expected (n, n) and (n, ...)")
    for k in range(n):
        p = k + int(np.argmax(np.abs(m[k:, k])))
        if m[p, k] == 0.0:
            raise ValueError("solve: the matrix is singular")
        if p != k:
            m[[k, p]], x[[k, p]] = m[[p, k]], x[[p, k]]
        for i in range(k + 1, n):
            f = m[i, k] / m[k, k]
            m[i, k:] -= f * m[k, k:]
            x[i] -= f * x[k]
    for k in range(n - 1, -1, -1):
        for j in range(k + 1, n):
            x[k] -= m[k, j] * x[j]
        x[k] /= m[k, k]
    return x


def lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least-squares ``x`` minimising |a x - b| for a tall, well-conditioned ``a`` (K, n), through
    the normal equations (a^T a) x = a^T b. ``b``: (K,) or (K, m)."""
    a = np.asarray(a, dtype=float)
    return solve(matmul(a.T, a), matmul(a.T, np.asarray(b, dtype=float)))


def line_fit(x, y) -> tuple[float, float]:
    """Slope and intercept of the least-squares line through the points (x, y), every sum taken
    with ``math.fsum`` (exactly rounded, so the same bits on any machine)."""
    xs, ys = [float(v) for v in np.ravel(x)], [float(v) for v in np.ravel(y)]
    if len(xs) != len(ys) or len(set(xs)) < 2:
        raise ValueError(f"line_fit: {len(xs)} x and {len(ys)} y: expected two or more distinct x")
    n = len(xs)
    mx, my = math.fsum(xs) / n, math.fsum(ys) / n
    sxx = math.fsum((u - mx) * (u - mx) for u in xs)
    sxy = math.fsum((u - mx) * (v - my) for u, v in zip(xs, ys, strict=True))
    slope = sxy / sxx
    return slope, my - slope * mx


def fir_decimate(padded: np.ndarray, taps: np.ndarray, factor: int, n_out: int) -> np.ndarray:
    """Every ``factor``-th output of ``np.convolve(padded, taps, "valid")`` along axis 0, for each
    column of ``padded`` (T, C): the taps accumulated one at a time, in a fixed order.
    Returns (n_out, C)."""
    h = np.asarray(taps, dtype=float)[::-1]  # convolution: the last tap meets the first sample
    span = factor * (n_out - 1) + 1
    out = np.zeros((n_out, padded.shape[1]))
    for k, c in enumerate(h):
        out += c * padded[k : k + span : factor]
    return out


def libraries() -> dict[str, str]:
    """What a demonstration's numbers depend on besides this package's code: the machine's
    architecture and the versions of Python, numpy and MuJoCo (recorded with a dataset, so that a
    dataset that differs can say what differs)."""
    import mujoco

    return {
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "mujoco": mujoco.__version__,
    }
