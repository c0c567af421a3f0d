"""Daylight animation: one set of form factors, a new emission side per frame.

Per frame only the light changes. The sun's irradiance comes from shadow rays
(``lamps.direct_irradiance`` with a SUN lamp), the sky's from the directions in which
each patch's form-factor rays left the scene (``FormFactors.sky_bins``):
H_sky,i = pi * sum_k L_k sky_bins[i, k]. The emission side is the still bake's
(``pipeline.emission``): emissive patches light the others by shadow rays, the solve
carries the reflected light B1 and the outgoing radiance is B = Le + B1.

The sun's shadow rays leave every frame from the same points: the points on the
patches and their light samples are kept once (``SunRays``), and a frame only traces,
from the patches facing the sun, one ray per point: along the sun's direction for a sun
of angular size zero, along the point's fixed offset in the disc turned to the frame's
sun for a disc sun (Blender's default, 0.526 degrees). The irradiance is the one
``lamps.direct_irradiance`` estimates from the same points and samples.

Frames are solved either as one block (all frames' columns in one system: one
factorisation or one sweep serves them all) or one after the other, each started from
its emission plus the interreflected light of a frame solved before (``SolvedLights``).
Each column is scaled to unit max |E A| before the solve (B is linear in E), so the
relative tolerance means the same for a dim evening frame as for noon.

Photometry: illuminance (lux) = 683 lm/W x the Rec. 709 luminance of the RGB irradiance
(Blender's convention: a watt is a watt at 555 nm). Daylight factor = interior
illuminance / unobstructed exterior horizontal illuminance under the CIE overcast sky,
in percent; the exterior reference counts the sky only (no ground, no sun).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from . import pipeline
from . import sky as skymodels
from .pipeline import BakeError, Light
from .solvers import solve
from .solvers.base import BREAKDOWN, CANCELLED, DIVERGED, Cancelled
from .sparse import one_blas_thread
from .system import RadiositySystem

LUMINOUS_EFFICACY = 683.0
# Most shadow-ray points kept for the suns (12 bytes each); above, they are drawn again
# every frame.
_SUN_POINTS_MAX = 1 << 24
LUMA = np.array([0.2126, 0.7152, 0.0722])
# Solved lights kept for the starts of later solves (``SolvedLights``): at most this
# many, in at most this many bytes (float32 E and B1).
_KEEP_SOLVED = 16
_KEEP_SOLVED_BYTES = 1 << 26


@dataclass
class SolvedFrames:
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
    shadow_rayed : (F, n, 3) float64 or None
        The part of the direct irradiance estimated with shadow rays (lamps, emitters),
        which the light at the corners evaluates again.
    """

    radiance: np.ndarray
    irradiance: np.ndarray
    lux: np.ndarray
    seconds: dict = field(default_factory=dict)
    solves: list = field(default_factory=list)
    histories: list = field(default_factory=list)
    solved: list = field(default_factory=list)
    failed: dict = field(default_factory=dict)
    shadow_rayed: np.ndarray = None


def clear_day(latitude, longitude, times, *, north_offset=0.0, sky_colour=(1.0, 1.0, 1.0)):
    """Daylight of a clear day at each of ``times`` (aware datetimes): sun lamp and CIE clear sky.

    Sun strength and sky illuminance follow ``sky.clear_day_illuminance``; with the sun
    below the horizon the frame is dark. Returns a list of ``pipeline.Light``.
    """
    from .lamps import Lamp
    from .sun_position import direction, solar_position

    lights = []
    for when in times:
        p = solar_position(when, latitude, longitude)
        towards = direction(p.azimuth, p.elevation, north_offset)
        direct, diffuse = skymodels.clear_day_illuminance(p.elevation)
        if direct <= 0:
            lights.append(Light())
            continue
        sun = Lamp(kind="SUN", color=(1.0, 1.0, 1.0), power=direct / LUMINOUS_EFFICACY,
                   direction=-towards)
        lights.append(Light([sun], skymodels.cie_clear(towards, diffuse / LUMINOUS_EFFICACY,
                                                          sky_colour)))
    return lights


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
        Shadow-ray points per patch for the sun and the other lamps.
    emitter_samples : int, optional
        Shadow-ray points per patch for the emissive patches (default ``samples``);
        their light is the same every frame and is estimated once.
    seed : int
    """

    def __init__(self, patches, ff, caster, *, method="auto", tol=1e-4, maxiter=None,
                 samples=16, emitter_samples=None, seed=0):
        self.patches, self.ff, self.caster = patches, ff, caster
        self.method, self.tol, self.maxiter = method, tol, maxiter
        self.samples, self.seed = samples, seed
        self.emitter_samples = samples if emitter_samples is None else emitter_samples
        self._emitters = None
        self._sun_rays = None
        self.solved = SolvedLights(patches.area)

    def emission(self, light) -> pipeline.Emission:
        """The direct light of ``light`` (a ``pipeline.Light``), as the still bake's."""
        if self._emitters is None:
            self._emitters = pipeline.emitter_light(self.patches, self.ff, self.caster,
                                                    samples=self.emitter_samples,
                                                    seed=self.seed)
        keep = self.patches.n * self.samples <= _SUN_POINTS_MAX
        suns = [lp for lp in light.lamps if keep and SunRays.serves(lp)]
        rest = [lp for lp in light.lamps if not (keep and SunRays.serves(lp))]
        em = pipeline.emission(self.patches, self.ff, self.caster,
                               pipeline.Light(rest, light.sky), samples=self.samples,
                               seed=self.seed, emitters=self._emitters)
        if not suns:
            return em
        if self._sun_rays is None:
            self._sun_rays = SunRays(self.patches, self.caster, self.samples, self.seed)
        H = self.ff.open_mean(sum(self._sun_rays.irradiance(lp) for lp in suns))
        sources = {**em.sources, "lamps": len(light.lamps), "lamp_samples": self.samples,
                   "lamp_kinds": sorted({lp.kind for lp in light.lamps})}
        lamps = em.lamps + H
        sources["lamp_irradiance_max"] = float(lamps.max())
        return replace(em, lamps=lamps, sources=sources)

    def solve(self, lights, mode="block", *, skip_failed=False,
              progress=None) -> SolvedFrames:
        """Solve every ``pipeline.Light`` in ``lights``; ``mode`` "block" or "sequential".

        Every light solved is kept in ``solved``; in sequential mode each frame starts
        from its emission plus the interreflected light of the kept light that fits it
        best (``SolvedLights``).
        With ``skip_failed`` a frame whose light cannot be computed (an exception from
        the lamps or the sky) is left out and reported in ``failed``; the others are solved.
        ``progress(fraction)`` is called after each frame's light and each solver
        iteration; it may raise ``Cancelled``, which stops the solve.
        """
        if mode not in ("block", "sequential"):
            raise ValueError(f"mode must be 'block' or 'sequential', not {mode!r}")
        # Its products and small mat-vecs beside the ray caster's threads (``sparse``).
        with one_blas_thread():
            return self._solve_frames(lights, mode, skip_failed, progress)

    def _solve_frames(self, lights, mode, skip_failed, progress):
        say = progress or (lambda fraction: None)
        seconds = {"emission": [], "solve": []}
        emissions, solved, failed = [], [], {}
        for i, light in enumerate(lights):
            say(0.5 * i / max(1, len(lights)))
            t = time.perf_counter()
            try:
                emissions.append(self.emission(light))
            except Exception as exc:  # noqa: BLE001 - reported per frame
                if not skip_failed:
                    raise
                failed[i] = f"{type(exc).__name__}: {exc}"
                continue
            solved.append(i)
            seconds["emission"].append(time.perf_counter() - t)
        E = [em.rhs(self.patches.rho) for em in emissions]
        solves, histories = [], []
        if mode == "block" and E:
            t = time.perf_counter()
            B, res = self._solve(np.concatenate(E, axis=1), None, lambda: say(0.75))
            seconds["block_solve"] = time.perf_counter() - t
            radiance = B.reshape(self.patches.n, len(E), 3).transpose(1, 0, 2)
            for e, b in zip(E, radiance):
                self.solved.add(e, b)
            solves.append(_summary(res))
            histories.append(res.history)
        else:
            radiance = []
            for k, e in enumerate(E):
                t = time.perf_counter()
                x0 = self.solved.start(e)
                B, res = self._solve(e, x0, lambda k=k: say(0.5 + 0.5 * k / len(E)))
                seconds["solve"].append(time.perf_counter() - t)
                self.solved.add(e, B)
                radiance.append(B)
                solves.append({**_summary(res), "start": "emission" if x0 is None
                               else "solved lights"})
                histories.append(res.history)
            radiance = np.array(radiance).reshape(len(E), self.patches.n, 3)
        direct = np.array([em.direct for em in emissions]).reshape(radiance.shape)
        irradiance = self._irradiance(direct, radiance)
        radiance = radiance + self.patches.emission
        shadow = np.array([em.shadow_rayed for em in emissions]).reshape(radiance.shape)
        return SolvedFrames(radiance, irradiance, illuminance(irradiance), seconds, solves,
                            histories, solved, failed, shadow)

    def daylight_factor(self, progress=None) -> np.ndarray:
        """Daylight factor (%) of every patch under the CIE overcast sky (no sun);
        ``progress`` as ``solve``'s."""
        light = Light(sky=skymodels.cie_overcast(1.0))
        res = self.solve([light], progress=progress)
        exterior = illuminance(skymodels.horizontal_irradiance(light.sky))
        return 100.0 * res.lux[0] / exterior

    def _solve(self, E, x0, tick=None):
        """B of the columns of E (each scaled to unit max |E A| for the solve), result.

        ``tick()`` runs after every iteration; a ``Cancelled`` it raises stops the solve
        and is raised again here."""
        scale = np.abs(E * self.patches.area[:, None]).max(axis=0)
        scale[scale == 0] = 1.0
        rho = np.tile(self.patches.rho, (1, E.shape[1] // 3))
        system = RadiositySystem(self.ff, rho, E / scale, self.patches.area)
        res = solve(system, self.method, tol=self.tol, maxiter=self.maxiter,
                    x0=None if x0 is None else x0 / scale,
                    callback=None if tick is None else lambda record: tick())
        if res.info == CANCELLED:
            raise Cancelled("bake cancelled")
        if not np.isfinite(res.B).all():
            raise ValueError(f"the solve produced non-finite values: {res.message}")
        if res.info in (BREAKDOWN, DIVERGED):
            raise BakeError(f"the solve failed ({res.message}), so nothing was stored: "
                            "choose another method (direct or gauss_seidel), or auto")
        return res.B * scale, res

    def _irradiance(self, direct, reflected):
        """(F, n, 3) total irradiance of every frame from its ``direct`` part and its
        solved ``reflected`` radiance B1 (no emission: pi F B1 is the light of the other
        surfaces after the first bounce, whose emitted part is in the direct term).

        Where rho > 0, H = pi B1 / rho (B1 = rho H / pi), as the still bake's
        ``pipeline.lighting_only``: no product with F; elsewhere direct + pi F B1.
        """
        rho = self.patches.rho
        with np.errstate(divide="ignore", invalid="ignore"):
            H = np.where(rho > 0, np.pi * reflected / rho, 0.0)
        if (rho > 0).all():
            return H
        F, n, _ = reflected.shape
        flat = reflected.transpose(1, 0, 2).reshape(n, F * 3)
        out = np.asarray(self.ff.matmul(flat), dtype=np.float64)
        indirect = np.pi * out.reshape(n, F, 3).transpose(1, 0, 2)
        return np.where(rho > 0, H, direct + indirect)


class SolvedLights:
    """Emissions E and solutions B1 (G B1 = E) of lights solved on one system, and
    the start they give a new E.

    The start is x0 = E + c (B1_k - E_k): the new light's own emission plus the
    interreflected part of the kept light k, scaled per column by the ratio of the
    two emissions' powers (sum A E), k the kept light whose scaled emission fits E
    best (area-weighted, least squares). Since G B1_k = E_k, its residual is
    (I - G)(E - c E_k) = rho F (E - c E_k): the first bounce of what the fit misses,
    where a start from E leaves rho F E. A moved patch of sun is in the miss twice
    (where it is and where it was), so the miss itself may exceed E, but the bounce
    of the two, of equal power, largely cancels away from them: the start is taken
    whenever a kept light has power where E has. ``start`` returns None (a start
    from E) otherwise. The kept lights are the last ``_KEEP_SOLVED`` (fewer above
    ``_KEEP_SOLVED_BYTES``), in float32.
    """

    def __init__(self, area, channels=3):
        self.area = np.asarray(area, dtype=np.float64)
        self.keep = max(1, min(_KEEP_SOLVED,
                               _KEEP_SOLVED_BYTES // max(1, 8 * len(self.area) * channels)))
        # Per light kept: E and B1 (n, c) float32, its power A E and |A E|^2 per column.
        self._E, self._B, self._power, self._norm = [], [], [], []

    def __len__(self):
        return len(self._E)

    def add(self, E, B):
        """Keep the emission E (n, c) and its solution B1 (n, c)."""
        E = np.asarray(E, dtype=np.float64)
        self._E.append(E.astype(np.float32))
        self._B.append(np.asarray(B, dtype=np.float32))
        self._power.append(self.area @ E)
        self._norm.append(np.sum((self.area[:, None] * E) ** 2, axis=0))
        for kept in (self._E, self._B, self._power, self._norm):
            del kept[:-self.keep]

    def fit(self, E):
        """(k, c, miss): the kept light k whose emission, scaled by c (c,) per column,
        fits ``E`` (n, c) best, and the fit's area-weighted squared miss relative to
        E's own; (None, None, inf) with nothing kept or E zero."""
        E = np.asarray(E, dtype=np.float64)
        AE = self.area[:, None] * E
        own = np.sum(AE * AE)
        best = (None, None, np.inf)
        if not own > 0:
            return best
        power, weighted = self.area @ E, (self.area[:, None] * AE).astype(np.float32)
        for k, (Ek, pk, nk) in enumerate(zip(self._E, self._power, self._norm)):
            c = np.divide(power, pk, out=np.zeros(len(pk)), where=pk != 0)
            # |A (E - c E_k)|^2 expanded: one float32 pass over E_k (a choice, not a
            # result: its rounding does not matter).
            cross = np.einsum("ij,ij->j", weighted, Ek).astype(np.float64)
            miss = max(0.0, float(own - 2 * c @ cross + (c * c) @ nk)) / own
            if miss < best[2]:
                best = (k, c, miss)
        return best

    def start(self, E):
        """The start for ``E`` (n, c) from the kept lights, or None (start from E)."""
        k, c, _ = self.fit(E)
        if k is None or not np.all(c[np.any(E != 0, axis=0)] != 0):
            return None
        return E + c * (self._B[k].astype(np.float64) - self._E[k])


class SunRays:
    """The shadow-ray points of ``lamps.direct_irradiance`` on every patch (``samples``
    per patch, ``seed``) and their light samples, kept for any number of suns.

    The points and the samples depend on the geometry and the seed only. A sun of
    angular size zero sends every ray of a patch along one line (the patch is flat:
    one cosine); a disc sun's rays take the still bake's directions in its cone (each
    point's fixed offset in the disc, rotated to the sun's direction), so a lone sun
    gets ``direct_irradiance``'s estimate from the same rays, over each patch's exposed
    part (``covers=COVER_REACH``, the still bake's). Rays are traced only where they
    leave a patch's front.
    """

    def __init__(self, patches, caster, samples, seed=0):
        from .lamps import COVER_REACH, _light_points, exposure_weights
        from .sampling import RaySampler

        n, N = patches.n, max(1, int(samples))
        self.patches, self.caster, self.N = patches, caster, N
        rng = np.random.default_rng(seed)  # direct_irradiance's draws, in its order
        pos_shift = rng.random((n, 4))
        self.light_shift = rng.random((1, n, 2))[0]  # of the first lamp lit
        self.template = _light_points(N)
        sampler = RaySampler(patches, N, caster.shift, caster.tri_offset)
        self.origins = np.empty((n, N, 3), np.float32)  # in the caster's coordinates
        self.weight = np.ones((n, N))
        step = max(1, (1 << 18) // N)
        for p0 in range(0, n, step):
            p1 = min(n, p0 + step)
            o, _ = sampler.rays(p0, p1, pos_shift[p0:p1])
            self.origins[p0:p1] = o.reshape(p1 - p0, N, 3)
            if N > 1:
                self.weight[p0:p1] = exposure_weights(
                    caster, o, np.repeat(patches.normal[p0:p1], N, axis=0),
                    COVER_REACH * np.sqrt(patches.area[p0:p1]), N).reshape(p1 - p0, N)
        self._unweighted = bool(np.all(self.weight == 1.0))  # no point covered

    @staticmethod
    def serves(lamp):
        """Whether ``lamp`` is a sun that casts shadows."""
        return lamp.kind == "SUN" and lamp.cast_shadow

    def irradiance(self, sun) -> np.ndarray:
        """(n, 3) irradiance of ``sun`` (``serves``) on every patch, shadows included."""
        towards = -np.asarray(sun.direction, dtype=np.float64)
        half = 0.5 * max(sun.angle, 0.0)
        cos = self.patches.normal @ towards
        # A disc reaches a patch whose view of its centre is up to half its size below
        # the horizon.
        facing = np.flatnonzero(cos > (-np.sin(half) if half > 0 else 0.0))
        lit = np.zeros(self.patches.n)
        if len(facing) and sun.power != 0 and np.any(sun.color != 0):
            if half > 0:
                lit[facing] = self._disc(facing, towards, half)
            else:
                lit[facing] = self._seen(facing, towards.astype(np.float32)[None])
                lit *= np.maximum(cos, 0.0)
        return np.outer(lit, sun.radiance())

    def _seen(self, facing, towards):
        """Fraction of the points of each of the ``facing`` patches that see ``towards``."""
        N, caster = self.N, self.caster
        step = max(1, (1 << 17) // N)

        def batch(k0):
            idx = facing[k0:k0 + step]
            o = self.origins[idx].reshape(-1, 3)
            lit = (caster.trace_local(o, towards, query="OCCLUDED", dists=1e30)
                   == -1).reshape(len(idx), N)
            if self._unweighted:  # the same mean, without a pass over the weights
                return np.count_nonzero(lit, axis=1) / N
            return (lit * self.weight[idx]).mean(axis=1)

        return np.concatenate(list(caster.map(batch, range(0, len(facing), step))))

    def _disc(self, facing, towards, half):
        """Mean of solid angle x cos x visibility over the points of each ``facing``
        patch, for a disc of half-angle ``half`` around ``towards``."""
        from .sampling import tangent_frames

        N, caster, template = self.N, self.caster, self.template
        t, b, axis = tangent_frames(towards[None])[0]  # the frame lamps._cone rotates into
        one_minus_cos = 1.0 - np.cos(half)
        solid = 2 * np.pi * one_minus_cos
        step = max(1, (1 << 17) // N)

        def batch(k0):
            idx = facing[k0:k0 + step]
            u = []
            for c in range(2):  # as lamps._estimate: both in [0, 1)
                uc = (template[:, c] + self.light_shift[idx, c, None]).reshape(-1)
                uc -= uc >= 1.0
                u.append(uc)
            cos_t = 1.0 - one_minus_cos * u[0]
            sin_t = np.sqrt(np.maximum(1.0 - cos_t ** 2, 0.0))
            phi = 2 * np.pi * u[1]
            w = ((sin_t * np.cos(phi))[:, None] * t + (sin_t * np.sin(phi))[:, None] * b
                 + cos_t[:, None] * axis)
            cos_x = np.einsum("ij,ij->i", w, np.repeat(self.patches.normal[idx], N, axis=0))
            live = np.flatnonzero(cos_x > 0)
            contrib = np.zeros(len(cos_x))
            if len(live):
                o = self.origins[idx].reshape(-1, 3)
                seen = caster.visible_local(o[live], w[live], np.full(len(live), 1e30))
                contrib[live[seen]] = solid * cos_x[live[seen]]
            return (contrib.reshape(len(idx), N) * self.weight[idx]).mean(axis=1)

        return np.concatenate(list(caster.map(batch, range(0, len(facing), step))))


class FrameGather:
    """A ``pipeline.GatherMatrix`` whose products go through ``sparse.CSRMatrix`` (its
    padded rows: one gather per entry serves every column), for many frames at once.

    ``frames`` computes the gathered irradiance of a list of frames in one product
    (the columns of all frames side by side), which ``pipeline.FrameCorners.light``
    takes per frame (``gathered``); ``irradiance`` computes one frame alone. The
    other attributes are the gather matrix's.
    """

    def __init__(self, gather):
        from .skydirs import NBINS
        from .sparse import CSRMatrix

        self.gather, self.nbins = gather, NBINS
        self.matrix = CSRMatrix(gather.indptr, gather.column, gather.weight,
                                (gather.m, gather.n + NBINS))

    def __getattr__(self, name):
        if name == "gather":  # not set yet (a copy being made): no recursion
            raise AttributeError(name)
        return getattr(self.gather, name)

    def frames(self, reflected, skies) -> np.ndarray:
        """(m, F, 3) irradiance of F frames of ``reflected`` (F, n, 3) B1 and ``skies``
        (F entries: None, uniform (3,) or per bin (NBINS, 3)), as
        ``GatherMatrix.irradiance`` of each."""
        F, n = len(reflected), self.gather.n
        if not len(self.gather.column):
            return np.zeros((self.gather.m, F, 3))
        table = np.zeros((n + self.nbins, F, 3), np.float32)
        table[:n] = np.maximum(np.asarray(reflected), 0.0).transpose(1, 0, 2)
        for k, sky in enumerate(skies):
            if sky is not None:
                table[n:, k] = np.broadcast_to(np.asarray(sky, dtype=np.float64),
                                               (self.nbins, 3))
        # On this thread only: the frames' corner rays are traced beside it
        # (``pipeline.FrameCorners.lamp_lights``).
        H = np.asarray(self.matrix.matmul(table.reshape(-1, 3 * F), split=False),
                       dtype=np.float64)
        return H.reshape(-1, F, 3)

    def irradiance(self, reflected, sky=None) -> np.ndarray:
        """(m, 3) irradiance, as ``GatherMatrix.irradiance``."""
        return self.frames(np.asarray(reflected)[None], [sky])[:, 0]


def _summary(res):
    return {"method": res.method, "iterations": res.iterations, "converged": res.converged,
            "message": res.message, "seconds": res.seconds}
