"""Sky radiance per world-direction bin (``skydirs``): uniform, CIE overcast, CIE clear.

A sky is an (NBINS, 3) array of radiance (W m^-2 sr^-1 per RGB channel) averaged over
each bin of ``skydirs``. A patch whose escaped rays fell into the bins with
cosine-weighted fractions f_k (``FormFactors.sky_bins``) receives the irradiance
H = pi * sum_k L_k f_k.

- ``uniform``: Blender's world colour, the same radiance in every direction (the world
  surrounds the scene, below the horizon too).
- ``cie_overcast``: the CIE standard overcast sky (Moon & Spencer 1942; CIE S 011,
  sky type 1): L(gamma) = L_z (1 + 2 sin gamma) / 3, gamma the elevation.
- ``cie_clear``: the CIE clear sky (CIE 1973; S 011 type 12), Kittler's formula
  L = L_z f(chi) phi(zeta) / (f(Z_s) phi(0)) with phi(zeta) = 1 - exp(-0.32 / cos zeta)
  and f(chi) = 0.91 + 10 exp(-3 chi) + 0.45 cos^2 chi (chi: angle to the sun).

CIE skies cover the upper hemisphere; ``with_ground`` adds a diffuse ground below. Each
CIE sky is scaled so that an unobstructed horizontal surface receives exactly the given
horizontal irradiance through these very bins (``horizontal_weights``), which makes the
daylight factor of an unobstructed horizontal patch exactly 100 %.
"""

from __future__ import annotations

import math

import numpy as np

from . import skydirs

# Sub-samples per bin side used to average a radiance distribution over each bin.
_SUB = 6


def _bin_edges():
    band, sector = np.divmod(np.arange(skydirs.NBINS), skydirs.SECTORS)
    dz = 2.0 / skydirs.BANDS
    dphi = 2.0 * np.pi / skydirs.SECTORS
    return -1.0 + band * dz, dz, sector * dphi, dphi


def horizontal_weights() -> np.ndarray:
    """(NBINS,) cosine-weighted fraction of the view of an unobstructed upward-facing patch.

    Exact per bin: integral of z over the bin's solid angle, over pi (sums to 1).
    """
    z0, dz, _, dphi = _bin_edges()
    z1 = z0 + dz
    lo, hi = np.clip(z0, 0.0, 1.0), np.clip(z1, 0.0, 1.0)
    return dphi * (hi * hi - lo * lo) / 2.0 / np.pi


def horizontal_irradiance(sky) -> np.ndarray:
    """Irradiance (3,) on an unobstructed horizontal surface under ``sky`` (NBINS, 3)."""
    return np.pi * horizontal_weights() @ np.asarray(sky, dtype=np.float64)


def bin_average(radiance) -> np.ndarray:
    """(NBINS,) mean over each bin of ``radiance(dirs (m, 3)) -> (m,)``."""
    z0, dz, p0, dphi = _bin_edges()
    t = (np.arange(_SUB) + 0.5) / _SUB
    z = (z0[:, None, None] + dz * t[None, :, None]) * np.ones((1, 1, _SUB))
    phi = (p0[:, None, None] + dphi * t[None, None, :]) * np.ones((1, _SUB, 1))
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    dirs = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1).reshape(-1, 3)
    return np.asarray(radiance(dirs), dtype=np.float64).reshape(skydirs.NBINS, -1).mean(axis=1)


def uniform(colour) -> np.ndarray:
    """Blender's world colour x strength as a sky: the same radiance (3,) in every bin."""
    c = np.asarray(colour, dtype=np.float64).reshape(3)
    return np.tile(c, (skydirs.NBINS, 1))


def _normalised(shape, horizontal, colour):
    """``shape`` (NBINS,) scaled to ``horizontal`` irradiance on a horizontal surface."""
    h = np.pi * horizontal_weights() @ shape
    if not h > 0:
        raise ValueError("the sky distribution is empty above the horizon")
    return (horizontal / h) * shape[:, None] * np.asarray(colour, dtype=np.float64)[None, :]


def cie_overcast(horizontal, colour=(1.0, 1.0, 1.0)) -> np.ndarray:
    """CIE standard overcast sky giving ``horizontal`` W/m^2 on an unobstructed horizontal surface.

    The zenith radiance is L_z = 9 H / (7 pi) analytically; the bins hold the bin
    means, rescaled so the horizontal irradiance through the bins is exact.
    """
    shape = bin_average(lambda d: np.where(d[:, 2] > 0, (1.0 + 2.0 * d[:, 2]) / 3.0, 0.0))
    return _normalised(shape, horizontal, colour)


def cie_clear(sun, horizontal, colour=(1.0, 1.0, 1.0)) -> np.ndarray:
    """CIE clear sky for the unit direction ``sun`` (towards the sun), scaled to ``horizontal``.

    ``horizontal`` is the diffuse (sky only) horizontal irradiance. A sun below the
    horizon is treated as on it (the formula is not defined below).
    """
    s = np.asarray(sun, dtype=np.float64)
    s = s / np.linalg.norm(s)
    if s[2] < 0:
        s = np.array([s[0], s[1], 0.0]) / max(np.hypot(s[0], s[1]), 1e-12)

    def radiance(d):
        up = d[:, 2]
        chi = np.arccos(np.clip(d @ s, -1.0, 1.0))
        f = 0.91 + 10.0 * np.exp(-3.0 * chi) + 0.45 * np.cos(chi) ** 2
        phi = 1.0 - np.exp(-0.32 / np.maximum(up, 1e-9))
        return np.where(up > 0, f * phi, 0.0)

    return _normalised(bin_average(radiance), horizontal, colour)


def with_ground(sky, albedo, horizontal) -> np.ndarray:
    """``sky`` plus, below the horizon, a diffuse ground of ``albedo`` under ``horizontal`` W/m^2.

    Bins straddling the horizon get the ground over their lower share of solid angle.
    """
    z0, dz, _, _ = _bin_edges()
    below = np.clip(-z0 / dz, 0.0, 1.0)[:, None]  # fraction of each bin below z = 0
    ground = albedo * np.asarray(horizontal, dtype=np.float64).reshape(1, 3) / np.pi
    return np.asarray(sky, dtype=np.float64) + below * ground


def clear_day_illuminance(elevation):
    """Clear-day illuminance (lux) at sun ``elevation`` (degrees): (direct normal, diffuse).

    Direct normal: E_xn exp(-c m) with E_xn = 127.5 klx (the solar illuminance
    constant), c = 0.21 (clear sky; IES Lighting Handbook) and the Kasten & Young (1989)
    air mass m. Diffuse horizontal: Krochmann & Seidl (1974) for the CIE clear sky,
    0.8 + 15.5 sqrt(sin elevation) klx. Both are 0 with the sun below the horizon.
    """
    if elevation <= 0:
        return 0.0, 0.0
    h = math.radians(elevation)
    air_mass = 1.0 / (math.sin(h) + 0.50572 * (elevation + 6.07995) ** -1.6364)
    return 127500.0 * math.exp(-0.21 * air_mass), 800.0 + 15500.0 * math.sqrt(math.sin(h))
