"""Daylight animation: one set of form factors, a new emission side per frame.

Per frame only the light changes. The sun's irradiance comes from shadow rays
(``lamps.direct_irradiance`` with a SUN lamp), the sky's from the directions in which
each patch's form-factor rays left the scene (``FormFactors.sky_bins``):
H_sky,i = pi * sum_k L_k sky_bins[i, k]. The solve is in radiance units, with the
emission side E = Le + rho * H / pi, and B the outgoing radiance.

Frames are solved either as one block (all frames' columns in one system: one
factorisation or one sweep serves them all) or one after the other, each warm-started
from the previous frame's radiance. Each column is scaled to unit max |E A| before the
solve (B is linear in E), so the relative tolerance means the same for a dim evening
frame as for noon.

Photometry: illuminance (lux) = 683 lm/W x the Rec. 709 luminance of the RGB irradiance
(Blender's convention: a watt is a watt at 555 nm). Daylight factor = interior
illuminance / unobstructed exterior horizontal illuminance under the CIE overcast sky,
in percent; the exterior reference counts the sky only (no ground, no sun).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import sky as skymodels
from .lamps import direct_irradiance
from .solvers import solve
from .system import RadiositySystem

LUMINOUS_EFFICACY = 683.0
LUMA = np.array([0.2126, 0.7152, 0.0722])


@dataclass
class Daylight:
    """The light of one frame: ``Lamp`` s (the sun, and any other) and a sky (NBINS, 3) or None."""

    lamps: list = field(default_factory=list)
    sky: np.ndarray = None


@dataclass
class FrameResults:
    """Solved frames, in the order given.

    Attributes
    ----------
    radiance : (F, n, 3) float64
        Outgoing radiance B of every patch (what the colour attribute shows).
    irradiance : (F, n, 3) float64
        Total irradiance on every patch: direct sun and sky plus interreflections.
    lux : (F, n) float64
        Illuminance (``illuminance(irradiance)``).
    seconds : dict
        ``emission`` and ``solve`` per frame (lists), ``block_solve`` for a block.
    solves : list of dict
        Method, iterations, converged and message of each solve (one for a block).
    histories : list of list
        The solver histories, one per solve.
    solved : list of int
        Positions (in the lights given) of the frames the arrays hold.
    failed : dict
        Position -> message of frames whose light could not be computed.
    """

    radiance: np.ndarray
    irradiance: np.ndarray
    lux: np.ndarray
    seconds: dict = field(default_factory=dict)
    solves: list = field(default_factory=list)
    histories: list = field(default_factory=list)
    solved: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)


def clear_day(latitude, longitude, times, *, north_offset=0.0, sky_colour=(1.0, 1.0, 1.0)):
    """Daylight of a clear day at each of ``times`` (aware datetimes): sun lamp and CIE clear sky.

    Sun strength and sky illuminance follow ``sky.clear_day_illuminance``; with the sun
    below the horizon the frame is dark. Returns a list of Daylight.
    """
    from .lamps import Lamp
    from .sun_position import direction, solar_position

    lights = []
    for when in times:
        p = solar_position(when, latitude, longitude)
        towards = direction(p.azimuth, p.elevation, north_offset)
        direct, diffuse = skymodels.clear_day_illuminance(p.elevation)
        if direct <= 0:
            lights.append(Daylight())
            continue
        sun = Lamp(kind="SUN", color=(1.0, 1.0, 1.0), power=direct / LUMINOUS_EFFICACY,
                   direction=-towards)
        lights.append(Daylight([sun], skymodels.cie_clear(towards, diffuse / LUMINOUS_EFFICACY,
                                                          sky_colour)))
    return lights


def sky_irradiance(ff, sky) -> np.ndarray:
    """Irradiance (n, 3) from a sky of radiance ``sky`` (NBINS, 3) through the escaped rays.

    Without ``ff.sky_bins`` only a uniform sky can be applied (from ``ff.sky``).
    """
    L = np.asarray(sky, dtype=np.float64)
    if ff.sky_bins is None:
        if not np.allclose(L, L[0]):
            raise ValueError("these form factors kept no escape directions (sky_bins): "
                             "only a uniform sky can light them; re-shoot them")
        return np.pi * np.outer(ff.sky, L[0])
    bins = ff.sky_bins
    if hasattr(bins, "matmul"):
        return np.pi * np.asarray(bins.matmul(L.astype(bins.dtype)), dtype=np.float64)
    return np.pi * (np.asarray(bins, dtype=np.float64) @ L)


def illuminance(irradiance) -> np.ndarray:
    """Illuminance (lux) of RGB irradiance (..., 3) in W/m^2: 683 x Rec. 709 luminance."""
    return LUMINOUS_EFFICACY * (np.asarray(irradiance) @ LUMA)


def plane_stats(values, area) -> dict:
    """min, area-weighted mean and max of per-patch ``values`` over patches of ``area``."""
    v = np.asarray(values, dtype=np.float64)
    return {"min": float(v.min()), "mean": float(area @ v / area.sum()), "max": float(v.max())}


class FrameSolver:
    """Emission sides and solves of frames that share ``patches`` and form factors ``ff``.

    Parameters
    ----------
    patches : PatchSet
        ``patches.emission`` (radiance of emissive materials) is added to every frame.
    ff : FormFactors
    caster : RayCaster
        Of the same triangles (shadow rays of the sun).
    method, tol, maxiter :
        Passed to ``solvers.solve`` (relative tolerance, per frame).
    samples : int
        Shadow-ray points per patch for the sun.
    seed : int
    """

    def __init__(self, patches, ff, caster, *, method="auto", tol=1e-4, maxiter=None,
                 samples=16, seed=0):
        self.patches, self.ff, self.caster = patches, ff, caster
        self.method, self.tol, self.maxiter = method, tol, maxiter
        self.samples, self.seed = samples, seed

    def direct(self, light) -> np.ndarray:
        """Irradiance (n, 3) straight from the lamps and the sky of ``light`` (a Daylight)."""
        H = np.zeros((self.patches.n, 3))
        if light.lamps:
            H += self.ff.open_mean(direct_irradiance(self.patches, self.caster, light.lamps,
                                                     samples=self.samples, seed=self.seed))
        if light.sky is not None:
            H += sky_irradiance(self.ff, light.sky)
        if not np.isfinite(H).all():
            raise ValueError("the sun or the sky gave non-finite irradiance")
        return H

    def emission(self, H) -> np.ndarray:
        """E = Le + rho H / pi for direct irradiance ``H`` (n, 3)."""
        return self.patches.emission + self.patches.rho * H / np.pi

    def solve(self, lights, mode="block", *, skip_failed=False) -> FrameResults:
        """Solve every Daylight in ``lights``; ``mode`` "block" or "sequential" (warm-started).

        With ``skip_failed`` a frame whose light cannot be computed (an exception from
        the lamps or the sky) is left out and reported in ``failed``; the others are solved.
        """
        if mode not in ("block", "sequential"):
            raise ValueError(f"mode must be 'block' or 'sequential', not {mode!r}")
        seconds = {"emission": [], "solve": []}
        direct, solved, failed = [], [], {}
        for i, light in enumerate(lights):
            t = time.perf_counter()
            try:
                direct.append(self.direct(light))
            except Exception as exc:  # noqa: BLE001 - reported per frame
                if not skip_failed:
                    raise
                failed[i] = f"{type(exc).__name__}: {exc}"
                continue
            solved.append(i)
            seconds["emission"].append(time.perf_counter() - t)
        E = [self.emission(H) for H in direct]
        solves, histories = [], []
        if mode == "block" and E:
            t = time.perf_counter()
            B, res = self._solve(np.concatenate(E, axis=1), None)
            seconds["block_solve"] = time.perf_counter() - t
            radiance = B.reshape(self.patches.n, len(E), 3).transpose(1, 0, 2)
            solves.append(_summary(res))
            histories.append(res.history)
        else:
            radiance, prev = [], None
            for e in E:
                t = time.perf_counter()
                prev, res = self._solve(e, prev)
                seconds["solve"].append(time.perf_counter() - t)
                radiance.append(prev)
                solves.append(_summary(res))
                histories.append(res.history)
            radiance = np.array(radiance).reshape(len(E), self.patches.n, 3)
        irradiance = np.array(direct).reshape(radiance.shape) + self._indirect(radiance)
        return FrameResults(radiance, irradiance, illuminance(irradiance), seconds, solves,
                            histories, solved, failed)

    def daylight_factor(self) -> np.ndarray:
        """Daylight factor (%) of every patch under the CIE overcast sky (no sun)."""
        light = Daylight(sky=skymodels.cie_overcast(1.0))
        res = self.solve([light])
        exterior = illuminance(skymodels.horizontal_irradiance(light.sky))
        return 100.0 * res.lux[0] / exterior

    def _solve(self, E, x0):
        """B of the columns of E (each scaled to unit max |E A| for the solve), result."""
        scale = np.abs(E * self.patches.area[:, None]).max(axis=0)
        scale[scale == 0] = 1.0
        rho = np.tile(self.patches.rho, (1, E.shape[1] // 3))
        system = RadiositySystem(self.ff, rho, E / scale, self.patches.area)
        res = solve(system, self.method, tol=self.tol, maxiter=self.maxiter,
                    x0=None if x0 is None else x0 / scale)
        if not np.isfinite(res.B).all():
            raise ValueError(f"the solve produced non-finite values: {res.message}")
        return res.B * scale, res

    def _indirect(self, radiance):
        """pi F B for every frame: irradiance from the other surfaces."""
        F, n, _ = radiance.shape
        flat = radiance.transpose(1, 0, 2).reshape(n, F * 3)
        out = np.asarray(self.ff.matmul(flat), dtype=np.float64)
        return np.pi * out.reshape(n, F, 3).transpose(1, 0, 2)


def _summary(res):
    return {"method": res.method, "iterations": res.iterations, "converged": res.converged,
            "message": res.message, "seconds": res.seconds}
