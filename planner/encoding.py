"""Spherical-vector encoding of a leg (SPSO, paper Eqs. 9 and 11), and its inverse.

A leg's N free waypoints are N segment vectors u_j = (rho_j, psi_j, phi_j) chained from the
leg start a (the last segment w_N -> b is implied):

    x_j = x_j-1 + rho_j cos(psi_j) cos(phi_j)
    y_j = y_j-1 + rho_j cos(psi_j) sin(phi_j)
    z_j = z_j-1 + rho_j sin(psi_j)

psi is the elevation (climb angle) in (-pi/2, pi/2) and phi the azimuth in the horizontal
plane, both absolute (ENU). The paper's Eq. 11 writes sin(psi) for the horizontal part, i.e. psi
measured from the vertical, but bounds psi to (-pi/2, pi/2) and calls it the climb angle; we
take the elevation reading, which is consistent with its bounds and with Eq. 5.

Bounds (``spherical_bounds``) are centred on the leg's direction as in Phung & Ha's SPSO:
phi in phi0 +- ``PHI_RANGE``, psi in psi0 +- ``PSI_RANGE`` (clipped to +-pi/2), rho in
[0, ``RHO_FACTOR`` * chord / (N + 1)] (twice the even spacing), where phi0, psi0 are the
azimuth and elevation of the chord a -> b. The paper's rho in (0, path_length) would let one
segment leave the corridor; a tighter bound is what makes the encoding useful.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
import numpy.typing as npt

try:
    import numba
except ImportError:  # pragma: no cover
    numba = None  # type: ignore[assignment]

#: half-width of the azimuth bounds around the chord's azimuth (radians): a T junction leg
#: needs segments up to ~90 degrees off its chord
PHI_RANGE = np.pi / 2
#: half-width of the elevation bounds around the chord's elevation (radians)
PSI_RANGE = np.pi / 3
#: rho upper bound as a multiple of chord / (N + 1)
RHO_FACTOR = 2.0


def spherical_bounds(a: npt.ArrayLike, b: npt.ArrayLike, n: int, phi_range: float = PHI_RANGE, psi_range: float = PSI_RANGE,
                     rho_factor: float = RHO_FACTOR) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) lower and upper bounds of (rho, psi, phi) for a leg a -> b."""
    d = np.asarray(b, float) - np.asarray(a, float)
    chord = float(np.linalg.norm(d))
    phi0 = float(np.arctan2(d[1], d[0]))
    psi0 = float(np.arctan2(d[2], np.hypot(d[0], d[1])))
    lo = np.array([0.0, max(psi0 - psi_range, -np.pi / 2), phi0 - phi_range])
    hi = np.array([rho_factor * chord / (n + 1), min(psi0 + psi_range, np.pi / 2), phi0 + phi_range])
    return np.tile(lo, (n, 1)), np.tile(hi, (n, 1))


def spherical_to_cartesian(S: npt.ArrayLike, a: npt.ArrayLike) -> np.ndarray:
    """(..., N, 3) spherical (rho, psi, phi) -> (..., N, 3) waypoints, chained from ``a``.

    Computed by the same numba routine (``sph_step``, sequential sums) that the cost kernel
    uses on spherical input, so a path and its cost agree bit for bit."""
    S = np.asarray(S, dtype=np.float64)
    lead = S.shape[:-2]
    flat = np.ascontiguousarray(S.reshape((-1,) + S.shape[-2:]))
    out = np.empty_like(flat)
    _sph2cart(flat, np.asarray(a, dtype=np.float64).reshape(3), out)
    return out.reshape(lead + S.shape[-2:])


F = TypeVar("F", bound=Callable[..., Any])


def _jit(f: F) -> F:
    """``f`` compiled by numba (``njit``, cached, GIL released), or ``f`` itself without numba.
    Typed as ``f``: the compiled dispatcher takes and returns what ``f`` does (numba is untyped,
    hence the cast)."""
    return cast(F, numba.njit(cache=True, nogil=True)(f)) if numba is not None else f


_PIO2 = math.pi / 2
_TWO_OVER_PI = 2.0 / math.pi


@_jit
def sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x) to ~1e-15 for |x| < 10: quadrant reduction and Taylor polynomials on
    [-pi/4, pi/4] (numba's libm calls cost ~10 ns each; this is ~2 ns)."""
    n = math.floor(x * _TWO_OVER_PI + 0.5)
    r = x - n * _PIO2
    z = r * r
    s = r * (1.0 + z * (-1.0 / 6 + z * (1.0 / 120 + z * (-1.0 / 5040 + z * (1.0 / 362880 + z * (
        -1.0 / 39916800 + z * (1.0 / 6227020800)))))))
    c = 1.0 + z * (-0.5 + z * (1.0 / 24 + z * (-1.0 / 720 + z * (1.0 / 40320 + z * (
        -1.0 / 3628800 + z * (1.0 / 479001600 + z * (-1.0 / 87178291200)))))))
    q = int(n) & 3
    if q == 0:
        return s, c
    if q == 1:
        return c, -s
    if q == 2:
        return -s, -c
    return -c, s


@_jit
def sph_step(rho: float, psi: float, phi: float) -> tuple[float, float, float]:
    """Cartesian step of one spherical segment vector (Eq. 11, elevation convention)."""
    sp, cp = sincos(psi)
    sf, cf = sincos(phi)
    h = rho * cp
    return h * cf, h * sf, rho * sp


@_jit
def _sph2cart(S: np.ndarray, a: np.ndarray, out: np.ndarray) -> None:
    for p in range(S.shape[0]):
        x = a[0]
        y = a[1]
        z = a[2]
        for j in range(S.shape[1]):
            dx, dy, dz = sph_step(S[p, j, 0], S[p, j, 1], S[p, j, 2])
            x += dx
            y += dy
            z += dz
            out[p, j, 0] = x
            out[p, j, 1] = y
            out[p, j, 2] = z


def cartesian_to_spherical(W: npt.ArrayLike, a: npt.ArrayLike) -> np.ndarray:
    """Inverse of ``spherical_to_cartesian`` (angles of zero-length steps are 0)."""
    W = np.asarray(W, dtype=np.float64)
    prev = np.concatenate([np.broadcast_to(np.asarray(a, float), W[..., :1, :].shape), W[..., :-1, :]], axis=-2)
    d = W - prev
    hl = np.hypot(d[..., 0], d[..., 1])
    rho = np.sqrt(hl ** 2 + d[..., 2] ** 2)
    return np.stack([rho, np.arctan2(d[..., 2], hl), np.arctan2(d[..., 1], d[..., 0])], axis=-1)
