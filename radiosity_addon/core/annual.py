"""Annual climate-based daylight metrics from a weather file: sDA, ASE, DA and UDI.

Daylight coefficients (Radiance's two-phase method, with the sun split off as in its
later phases): the illuminance at work-plane point p in hour h is

    E(h, p) = tau [ sum_k D[p, k] L_k(h) + E_n(h) S[p, s(h)] + E_n(h) max(0, n_p . s_h) v_p(h) ]

- ``L_k(h)``: luminance (cd/m^2) of sky bin k (``skydirs``' 512 bins): the Perez sky
  above the horizon (``perez.sky_luminance``), a uniform diffuse ground below, of
  luminance ``ground_albedo`` x global horizontal illuminance / pi (unshaded ground).
- ``D[p, k] = pi f_pk + D_ind[p, g(k)] / |g|``: the direct view of the bin from p (the
  escaped-ray fractions ``FormFactors.sky_bins``) plus the interreflected light,
  solved once per *group* of bins (``sky_groups``: the upper hemisphere cut into
  ``bands x sectors`` groups of whole bins, the ground one group) as one block solve,
  each column lit by unit luminance over its group.
- ``S[p, j]``: interreflected light per unit direct normal illuminance of a sun in sun
  bin j. The suns of all hours are binned on an equal-area grid of the upper
  hemisphere (``sun_bins``: bands in sin(elevation) x azimuth sectors); each occupied
  bin is one column of the same block solve, with a sun at the illuminance-weighted
  mean direction of its hours, its shadow rays from ``sun_samples`` points per patch.
- The last term, the direct sun on p, is exact per hour: one shadow ray from the
  patch centroid towards the hour's sun (``v_p(h)`` is 1 when it escapes). It alone
  makes ASE, which counts direct sun only (IES LM-83-12).

The block solve is cheap because only the bounces after the first need the whole
scene: the first bounce is exact, pi F[wp] E, and the rest is solved on clusters of
about ``cluster`` x ``cluster`` neighbouring patches of one surface (``clusters``),
where the interreflected light varies slowly (``docs/annual.md`` gives the measured
difference from solving every patch).

Photometry: everything is in lux and cd/m^2 with white light, which is the add-on's
convention (``daylight.illuminance``: 683 lm/W x Rec. 709 luma of RGB watts) for
light of equal RGB. Levels come from the file's illuminance columns (direct normal and
diffuse horizontal), the sky's shape from its irradiance columns; a file without
illuminance gets Perez et al.'s (1990) luminous efficacies (``perez.efficacies``).
With ``colour="luminance"`` (default) the interreflection is solved in one channel with
each patch's Rec. 709 luminance reflectance; ``colour="rgb"`` solves the three channels
and takes the luma of the result (three times the work; ``docs/annual.md`` gives the
measured difference).

Hours: LM-83's 8:00-18:00 local standard time, every day: the EPW rows of the hours
ending 9:00-18:00, 3650 hours. The sun is computed at each hour's midpoint
(``sun_position.solar_position``, the file's time zone, a fixed non-leap year
``YEAR``), since an EPW row holds the hour *ending* at its time stamp.

Left out: blinds and their operation (LM-83's sDA assumes blinds that close when more
than 2 % of the points see direct sun; here they stay open), glazing other than one
transmittance ``tau`` applied to all daylight (no angular dependence, no frames), the
shading of the ground by the building, and a sky that changes within an hour.
"""

from __future__ import annotations

import datetime as _dt
import time
from dataclasses import dataclass, field

import numpy as np

from . import perez, skydirs
from .daylight import LUMA
from .lamps import COVER_REACH, Lamp, direct_irradiance, irradiance_at
from .solvers import solve
from .solvers.base import Cancelled
from .sun_position import direction, solar_position
from .system import RadiositySystem

# A non-leap year for the sun's position: a typical meteorological year mixes years.
YEAR = 2019
# LM-83's daily window as EPW hour stamps (the hour ending at): 9..18 is 8:00-18:00.
LM83_HOURS = tuple(range(9, 19))
# Shadow rays traced per Embree call for the exact direct sun (bounds memory).
_RAY_CHUNK = 1 << 20


@dataclass
class Climate:
    """The hourly light of the chosen hours, ready for the coefficients.

    Attributes
    ----------
    hours : (H,) int
        Row of each hour in the year (0 = 1 January, hour ending 1:00).
    sun : (H, 3)
        Unit vector towards the sun (world frame: +X east, +Y north, +Z up, turned by
        ``north_offset``).
    elevation : (H,)
        Sun elevation, degrees (refraction included).
    sun_lux : (H,)
        Direct normal illuminance used (0 with the sun below the horizon).
    sky : (H, NBINS)
        Luminance per bin, cd/m^2 (Perez sky above, ground below).
    diffuse_lux, global_lux : (H,)
        Diffuse horizontal illuminance of the file, and the unobstructed global
        horizontal illuminance the model gives (diffuse + direct x sin elevation).
    notes : list of str
    """

    hours: np.ndarray
    sun: np.ndarray
    elevation: np.ndarray
    sun_lux: np.ndarray
    sky: np.ndarray
    diffuse_lux: np.ndarray
    global_lux: np.ndarray
    notes: list = field(default_factory=list)


@dataclass
class AnnualResult:
    """Per-point annual statistics of a work plane and its area-weighted metrics.

    Attributes
    ----------
    lux : (H, m) float32
        Illuminance at each work-plane patch in each hour (sky, sun and interreflection).
    direct_sun_lux : (H, m) float32
        The direct sun alone (what ASE counts).
    da : (m,)
        Daylight autonomy: fraction of the hours with at least ``threshold`` lux.
    sun_hours : (m,) int
        Hours with more than ``ase_lux`` of direct sun.
    udi : dict of str -> (m,)
        Fractions of the hours below, within and above ``udi_bounds`` (``"low"``,
        ``"useful"``, ``"high"``).
    sda, ase : float
        Area fractions (0..1): points with ``da >= sda_fraction``; points with
        ``sun_hours > ase_hours``.
    settings : dict
        Every threshold and default used.
    seconds : dict
        ``climate``, ``sun_bins``, ``solve``, ``direct_sun``, ``hours``, ``metrics``.
    notes : list of str
    """

    lux: np.ndarray
    direct_sun_lux: np.ndarray
    da: np.ndarray
    sun_hours: np.ndarray
    udi: dict
    sda: float
    ase: float
    settings: dict
    seconds: dict
    notes: list = field(default_factory=list)


def lm83_hours(weather) -> np.ndarray:
    """Rows (0..8759) of the LM-83 hours, 8:00-18:00 local standard time: 3650 of them."""
    return np.flatnonzero(np.isin(weather.hour, LM83_HOURS))


def check_site(weather, latitude, longitude, max_distance_km=100.0):
    """Refuse a weather file whose site lies more than ``max_distance_km`` from the scene's.

    Raises ``ValueError`` naming both places and the distance; ``max_distance_km``
    None accepts any file.
    """
    if not (-90 <= latitude <= 90 and -180 <= longitude <= 180):
        raise ValueError(f"the site latitude {latitude:g} / longitude {longitude:g} is not "
                         "a place on earth (degrees, north and east positive)")
    d = weather.distance_km(latitude, longitude)
    if max_distance_km is not None and d > max_distance_km:
        raise ValueError(
            f"the weather file is for {weather.city} ({weather.latitude:.2f}, "
            f"{weather.longitude:.2f}), {d:.0f} km from the site ({latitude:.2f}, "
            f"{longitude:.2f}); more than {max_distance_km:g} km apart, its sun and climate "
            "do not belong to this site. Use a file for the site, or pass "
            "max_distance_km=None to accept it anyway")
    return d


def climate(weather, hours=None, *, ground_albedo=0.2, north_offset=0.0) -> Climate:
    """Sun and sky of ``hours`` (rows of the year; default ``lm83_hours``) of ``weather``.

    Hours whose file gives direct light while the sun at the hour's midpoint is below
    the horizon lose that direct light (counted in ``notes``).
    """
    if not 0.0 <= ground_albedo <= 1.0:
        raise ValueError(f"ground_albedo must lie in [0, 1], not {ground_albedo!r}")
    hours = lm83_hours(weather) if hours is None else np.asarray(hours, dtype=np.int64)
    if len(hours) == 0:
        raise ValueError("no hours were chosen")
    if hours.min() < 0 or hours.max() >= len(weather.hour):
        raise ValueError(f"hours must be rows 0..{len(weather.hour) - 1} of the year")
    d = weather.data
    tz = _dt.timezone(_dt.timedelta(hours=weather.time_zone))
    day_of_year = hours // 24 + 1
    sun = np.empty((len(hours), 3))
    elevation = np.empty(len(hours))
    start = _dt.datetime(YEAR, 1, 1, tzinfo=tz)
    for i, h in enumerate(hours):
        when = start + _dt.timedelta(hours=float(h) + 0.5)  # midpoint of the hour ending h+1
        p = solar_position(when, weather.latitude, weather.longitude)
        elevation[i] = p.elevation
        sun[i] = direction(p.azimuth, p.elevation, north_offset)
    dni = d["direct_normal_irradiance"][hours]
    dhi = d["diffuse_horizontal_irradiance"][hours]
    notes = list(weather.notes)
    if weather.has_illuminance:
        dn_lux = d["direct_normal_illuminance"][hours]
        dh_lux = d["diffuse_horizontal_illuminance"][hours]
    else:
        k_dir, k_dif = perez.efficacies(dni, dhi, elevation, day_of_year, d["dew_point"][hours])
        dn_lux, dh_lux = dni * k_dir, dhi * k_dif
        notes.append("the file has no illuminance: Perez (1990) luminous efficacies used")
    down = (elevation <= 0) & (dn_lux > 0)
    if down.any():
        notes.append(f"{int(down.sum())} hour(s) with direct light in the file while the sun "
                     "is below the horizon at the hour's midpoint: their direct light is "
                     "dropped")
    sun_lux = np.where(elevation > 0, dn_lux, 0.0)
    sky = perez.sky_luminance(sun, elevation, dni, dhi, dh_lux, day_of_year)
    glob = dh_lux + sun_lux * np.maximum(np.sin(np.radians(elevation)), 0.0)
    sky[:, : skydirs.NBINS // 2] = (ground_albedo * glob / np.pi)[:, None]
    return Climate(hours, sun, elevation, sun_lux, sky, dh_lux, glob, notes)


def group_of_bins(sky_groups=(4, 8)) -> np.ndarray:
    """(NBINS,) group of each ``skydirs`` bin: 0 the ground, 1.. the sky groups."""
    bands, sectors = sky_groups
    up = skydirs.BANDS // 2
    if up % bands or skydirs.SECTORS % sectors or bands < 1 or sectors < 1:
        raise ValueError(f"sky_groups {sky_groups!r} must divide the {up} bands above the "
                         f"horizon and the {skydirs.SECTORS} sectors")
    band, sector = np.divmod(np.arange(skydirs.NBINS), skydirs.SECTORS)
    g = 1 + ((band - up) // (up // bands)) * sectors + sector // (skydirs.SECTORS // sectors)
    return np.where(band < up, 0, g)


def sun_bin_index(sun, sun_bins=(8, 32)) -> np.ndarray:
    """Bin of each unit ``sun`` (H, 3) above the horizon: equal-area bands in z x sectors."""
    bands, sectors = sun_bins
    band = np.clip(np.floor(sun[:, 2] * bands), 0, bands - 1).astype(np.int64)
    phi = np.arctan2(sun[:, 1], sun[:, 0]) % (2.0 * np.pi)
    sector = np.floor(phi * sectors / (2.0 * np.pi)).astype(np.int64) % sectors
    return band * sectors + sector


def annual(patches, ff, caster, work_plane, weather, *, site=None, max_distance_km=100.0,
           hours=None, transmittance=1.0, ground_albedo=0.2, north_offset=0.0,
           colour="luminance", sky_groups=(4, 8), sun_bins=(8, 32), sun_samples=1,
           cluster=3.0, method="cg", tol=1e-3, threshold=300.0, sda_fraction=0.5, ase_lux=1000.0,
           ase_hours=250, udi_bounds=(100.0, 3000.0), seed=0, progress=None) -> AnnualResult:
    """sDA, ASE, daylight autonomy and UDI of the ``work_plane`` patches over a year.

    Parameters
    ----------
    patches : PatchSet
    ff : FormFactors
        Of ``patches``, with ``sky_bins`` (shooting keeps them).
    caster : RayCaster
        Of the same triangles.
    work_plane : sequence of int
        Patch indices of the work plane (the sensor points: one per patch, at its
        centroid, facing its normal; metrics are weighted by patch area).
    weather : epw.Weather
    site : (latitude, longitude), optional
        The scene's place; a file farther than ``max_distance_km`` (default 100 km) is
        refused (``check_site``).
    hours : rows of the year, optional
        Default: ``lm83_hours`` (3650).
    transmittance : float
        One glazing factor on all daylight (default 1: an open opening).
    ground_albedo : float
        Default 0.2.
    north_offset : float
        Degrees north is turned anticlockwise from +Y (Blender's Sun Position add-on).
    colour : {"luminance", "rgb"}
    sky_groups, sun_bins : (bands, sectors)
        Defaults (4, 8) and (8, 32) (see the module docstring).
    sun_samples : int
        Shadow-ray points per patch for each sun bin's light (default 1: the centroid;
        more: the stratified patch mean of ``lamps.direct_irradiance``).
    cluster : float
        Bounces after the first are solved on clusters of patches about ``cluster``
        patch sides across (``clusters``; default 3, about 9 patches a cluster);
        1 solves every patch.
    method, tol
        For ``solvers.solve`` (default CG to 1e-3, relative, per column).
    threshold, sda_fraction : float
        sDA300/50%: 300 lux for at least 50 % of the hours.
    ase_lux, ase_hours : float, int
        ASE1000,250h: more than 1000 lux of direct sun for more than 250 hours.
    udi_bounds : (low, high)
        UDI ranges: below ``low`` (100 lux), ``low``..``high`` inclusive (3000 lux),
        above ``high``.
    seed : int
        Of the stratified sun samples (``sun_samples`` > 1).
    progress : callable, optional
        ``progress(phase, fraction)`` during the work; it may raise (e.g.
        ``solvers.base.Cancelled``), which stops the work and is raised again.

    Raises
    ------
    ValueError
        Before any solve, for every input that cannot give a result (the message says
        which and why).
    """
    wp = _check(patches, ff, work_plane, transmittance, colour, threshold, sda_fraction,
                udi_bounds, sun_samples, sun_bins)
    settings = dict(hours="LM-83 8:00-18:00" if hours is None else "given",
                    transmittance=transmittance, ground_albedo=ground_albedo,
                    north_offset=north_offset, colour=colour, sky_groups=tuple(sky_groups),
                    sun_bins=tuple(sun_bins), sun_samples=sun_samples, cluster=cluster,
                    method=method, tol=tol,
                    threshold=threshold, sda_fraction=sda_fraction, ase_lux=ase_lux,
                    ase_hours=ase_hours, udi_bounds=tuple(udi_bounds), year=YEAR,
                    weighting="patch area")
    groups = group_of_bins(sky_groups)
    say = progress or (lambda phase, fraction: None)
    notes = []
    if site is not None:
        km = check_site(weather, *site, max_distance_km=max_distance_km)
        settings["site_distance_km"] = km
    seconds = {}
    t = time.perf_counter()
    clim = climate(weather, hours, ground_albedo=ground_albedo, north_offset=north_offset)
    notes += clim.notes
    if not (clim.diffuse_lux > 0).any() and not (clim.sun_lux > 0).any():
        raise ValueError("none of the chosen hours has daylight in the weather file (no "
                         "diffuse or direct light): there is nothing to compute")
    seconds["climate"] = time.perf_counter() - t

    t = time.perf_counter()
    sunny = np.flatnonzero(clim.sun_lux > 0)
    sbin = sun_bin_index(clim.sun[sunny], sun_bins)
    used, which = np.unique(sbin, return_inverse=True)
    weights = clim.sun_lux[sunny]
    mean = np.zeros((len(used), 3))
    np.add.at(mean, which, clim.sun[sunny] * weights[:, None])
    mean /= np.linalg.norm(mean, axis=1)[:, None]
    suns = [Lamp(kind="SUN", color=(1.0, 1.0, 1.0), power=1.0, direction=-d) for d in mean]
    H_sun = []
    for k, s in enumerate(suns):
        say("sun positions", k / len(suns))
        H_sun.append(_sun_on_patches(patches, ff, caster, s, sun_samples, seed))
    seconds["sun_bins"] = time.perf_counter() - t
    say("daylight coefficients", 0.0)

    t = time.perf_counter()
    bins = np.asarray(_dense(ff.sky_bins), dtype=np.float32)
    indicator = np.zeros((skydirs.NBINS, groups.max() + 1), dtype=np.float32)
    indicator[np.arange(skydirs.NBINS), groups] = 1.0
    H = np.concatenate([np.pi * (bins @ indicator).astype(np.float64)]
                       + [h[:, None] for h in H_sun], axis=1)
    indirect, info = _interreflection(patches, ff, H, wp, colour, method, tol,
                                      clusters(patches, cluster),
                                      lambda: say("daylight coefficients", 0.5))
    size = np.bincount(groups)
    D = (np.pi * bins[wp] + (indirect[:, : len(size)] / size)[:, groups]).astype(np.float32)
    S = indirect[:, len(size):].astype(np.float32)
    seconds["solve"] = time.perf_counter() - t
    settings.update(sun_bins_used=len(used), solve=info)

    t = time.perf_counter()
    say("direct sun", 0.0)
    direct = _direct_sun(patches, caster, wp, clim, sunny,
                         lambda f: say("direct sun", f))
    seconds["direct_sun"] = time.perf_counter() - t
    say("hours", 0.0)

    t = time.perf_counter()
    # The ground is uniform: its 256 bins act as one column.
    up = skydirs.NBINS // 2
    lux = np.concatenate([clim.sky[:, :1], clim.sky[:, up:]], axis=1).astype(np.float32) @ \
        np.concatenate([D[:, :up].sum(axis=1, keepdims=True), D[:, up:]], axis=1).T
    lux[sunny] += clim.sun_lux[sunny, None].astype(np.float32) * S.T[which]
    lux += direct
    lux *= np.float32(transmittance)
    direct *= np.float32(transmittance)
    seconds["hours"] = time.perf_counter() - t

    t = time.perf_counter()
    res = metrics(lux, direct, patches.area[wp], threshold=threshold,
                  sda_fraction=sda_fraction, ase_lux=ase_lux, ase_hours=ase_hours,
                  udi_bounds=udi_bounds)
    seconds["metrics"] = time.perf_counter() - t
    res.settings, res.seconds, res.notes = settings, seconds, notes
    return res


def metrics(lux, direct_sun_lux, area, *, threshold=300.0, sda_fraction=0.5, ase_lux=1000.0,
            ase_hours=250, udi_bounds=(100.0, 3000.0)) -> AnnualResult:
    """The statistics of ``annual`` from hourly illuminance (H, m) and point areas (m,)."""
    area = np.asarray(area, dtype=np.float64)
    w = area / area.sum()
    da = (lux >= threshold).mean(axis=0)
    sun_hours = (direct_sun_lux > ase_lux).sum(axis=0)
    lo, hi = udi_bounds
    udi = {"low": (lux < lo).mean(axis=0), "useful": ((lux >= lo) & (lux <= hi)).mean(axis=0),
           "high": (lux > hi).mean(axis=0)}
    return AnnualResult(lux, direct_sun_lux, da, sun_hours, udi,
                        float(w @ (da >= sda_fraction)), float(w @ (sun_hours > ase_hours)),
                        {}, {})


def _check(patches, ff, work_plane, transmittance, colour, threshold, sda_fraction,
           udi_bounds, sun_samples, sun_bins):
    wp = np.asarray(work_plane).reshape(-1)
    if len(wp) == 0:
        raise ValueError("the work plane is empty: give the indices of the patches that "
                         "form it (for instance the patches of a desk-height plane)")
    if not np.issubdtype(wp.dtype, np.integer):
        raise ValueError(f"work-plane indices must be integers, got {wp.dtype}")
    if wp.min() < 0 or wp.max() >= patches.n:
        raise ValueError(f"work-plane index {int(wp.min() if wp.min() < 0 else wp.max())} "
                         f"is not a patch (there are {patches.n})")
    if len(np.unique(wp)) != len(wp):
        raise ValueError("the work plane lists a patch twice")
    if ff.n != patches.n:
        raise ValueError(f"the form factors have {ff.n} patches, the scene {patches.n}")
    if ff.sky_bins is None:
        raise ValueError("these form factors kept no escape directions (sky_bins), which "
                         "the sky needs: compute them by shooting")
    if not 0.0 < transmittance <= 1.0:
        raise ValueError(f"transmittance must lie in (0, 1], not {transmittance!r}")
    if colour not in ("luminance", "rgb"):
        raise ValueError(f"colour must be 'luminance' or 'rgb', not {colour!r}")
    if not threshold > 0 or not 0.0 < sda_fraction <= 1.0:
        raise ValueError("the sDA threshold must be positive and its fraction in (0, 1]")
    if not 0.0 <= udi_bounds[0] < udi_bounds[1]:
        raise ValueError(f"udi_bounds must be (low, high) with 0 <= low < high, not {udi_bounds!r}")
    if int(sun_samples) < 1:
        raise ValueError("sun_samples must be at least 1")
    if len(sun_bins) != 2 or min(sun_bins) < 1:
        raise ValueError(f"sun_bins must be (bands, sectors), both at least 1, not {sun_bins!r}")
    return wp.astype(np.int64)


def _sun_on_patches(patches, ff, caster, sun, samples, seed):
    """(n,) irradiance per unit normal irradiance of ``sun`` (a Lamp): at the centroids
    for ``samples`` 1, else the stratified mean over each patch's exposed part, as a
    still bake and the daylight frames take it (``lamps.direct_irradiance(covers=)``)."""
    if samples == 1:
        return irradiance_at(patches.centroid, patches.normal, caster, [sun], samples=1)[:, 0]
    return ff.open_mean(direct_irradiance(patches, caster, [sun], samples=samples,
                                          seed=seed, covers=COVER_REACH))[:, 0]


def _dense(bins):
    return bins.to_dense() if hasattr(bins, "to_dense") else np.asarray(bins)


def clusters(patches, factor=2.0):
    """Cluster id (n,) of each patch for the interreflection solve, or None (``factor`` <= 1).

    Patches of one owner (``patches.names``), one reflectance and one facing (normal
    to 1/8) are grouped by cubic cells of side ``factor`` x the median patch side.
    """
    if factor <= 1:
        return None
    n = patches.n
    names = patches.names if len(patches.names) == n else [""] * n
    owner = np.unique(np.asarray(names, dtype=object).astype(str), return_inverse=True)[1]
    side = factor * float(np.median(np.sqrt(patches.area)))
    key = np.column_stack([owner, np.round(patches.rho * 1000).astype(np.int64),
                           np.round(patches.normal * 8).astype(np.int64),
                           np.floor(patches.centroid / side).astype(np.int64)])
    return np.unique(key, axis=0, return_inverse=True)[1].reshape(-1)


def _interreflection(patches, ff, H, wp, colour, method, tol, cluster, tick=None):
    """(m, c) interreflected illuminance at ``wp`` for direct illuminance columns ``H`` (n, c).

    ``tick()`` runs after every iteration of the solve; what it raises stops it.

    With ``cluster`` (``clusters``) the bounces after the first are solved on the
    clusters: the first bounce from every patch is exact, pi F[wp] E; the rest,
    pi F[wp] (B - E), takes B - E constant over each cluster. Otherwise the full system.
    """
    if colour == "luminance":
        rho = np.repeat((patches.rho @ LUMA)[:, None], H.shape[1], axis=1)
        E = rho * H / np.pi
    else:
        E = np.concatenate([patches.rho[:, [c]] * H / np.pi for c in range(3)], axis=1)
        rho = np.repeat(patches.rho, H.shape[1], axis=1)
    live = np.flatnonzero(np.abs(E).max(axis=0) > 0)
    out = np.zeros((len(wp), E.shape[1]))
    info = {"columns": int(E.shape[1]), "columns_solved": int(len(live))}
    if len(live):
        E, rho = E[:, live], rho[:, live]
        if cluster is None:
            B, res = _solve(ff, rho, E, patches.area, method, tol, tick)
            out[:, live] = np.pi * np.asarray(ff.matmul(B), dtype=np.float64)[wp]
        else:
            F_wp, F_wp_cols, F_c, area_c = _aggregate(ff, patches.area, cluster, wp)
            E_c = _cluster_mean(E, patches.area, cluster, area_c)
            rho_c = _cluster_mean(rho, patches.area, cluster, area_c)
            B_c, res = _solve(F_c, rho_c, E_c, area_c, method, tol, tick)
            out[:, live] = np.pi * (F_wp @ E.astype(np.float32)
                                    + F_wp_cols @ (B_c - E_c).astype(np.float32))
            info["clusters"] = int(len(area_c))
        info.update(method=res.method, iterations=res.iterations, converged=res.converged,
                    message=res.message)
    if colour == "rgb":
        c = H.shape[1]
        out = sum(LUMA[k] * out[:, k * c:(k + 1) * c] for k in range(3))
    return out, info


def _solve(F, rho, E, area, method, tol, tick=None):
    """B of ``E`` (n, c), each column scaled to unit max |E A| for the solve (B is linear);
    ``tick()`` after every iteration (an exception it raises stops the solve, and is
    raised again)."""
    scale = np.abs(E * area[:, None]).max(axis=0)
    raised = []

    def callback(record):
        try:
            tick()
        except BaseException as exc:  # noqa: BLE001 - raised again below
            raised.append(exc)
            raise Cancelled(str(exc)) from exc

    # No search for proportional columns: the lights of different bins never are.
    res = solve(RadiositySystem(F, rho, E / scale, area), method, tol=tol, reduce=False,
                callback=None if tick is None else callback)
    if raised:
        raise raised[0]
    if not np.isfinite(res.B).all():
        raise ValueError(f"the solve produced non-finite values: {res.message}")
    return res.B * scale, res


def _cluster_mean(X, area, cluster, area_c):
    """Area-weighted mean of the rows of ``X`` (n, c) over each cluster: (clusters, c)."""
    out = np.zeros((len(area_c), X.shape[1]))
    np.add.at(out, cluster, area[:, None] * X)
    return out / area_c[:, None]


def _aggregate(ff, area, cluster, wp):
    """Form factors summed over clusters, from the stored entries (no dense n x n copy).

    Returns F[wp] (m, n) and F[wp] summed over each cluster's columns (m, clusters),
    the clusters' own form factors (area-weighted row means of F summed over
    columns, (clusters, clusters)), all float32, and the clusters' areas.
    """
    n, nc, m = ff.n, int(cluster.max()) + 1, len(wp)
    r, c, v = _entries(ff.matrix)
    area_c = np.bincount(cluster, area, minlength=nc)
    F_c = np.bincount(cluster[r] * nc + cluster[c], v * area[r],
                      minlength=nc * nc).reshape(nc, nc) / area_c[:, None]
    where = np.full(n, -1)
    where[wp] = np.arange(m)
    mine = where[r] >= 0
    r, c, v = where[r[mine]], c[mine], v[mine]
    F_wp = np.zeros((m, n), dtype=np.float32)
    F_wp[r, c] = v  # stored entries are distinct (row, column) pairs
    F_wp_cols = np.bincount(r * nc + cluster[c], v, minlength=m * nc).reshape(m, nc)
    return F_wp, F_wp_cols.astype(np.float32), F_c.astype(np.float32), area_c


def _entries(matrix):
    """(rows, columns, values float64) of the non-zero entries of a ``matrix.py`` matrix."""
    if hasattr(matrix, "indptr"):
        return matrix.row_ids(), matrix.indices, matrix.data.astype(np.float64)
    a = matrix.to_dense()
    r, c = np.nonzero(a)
    return r, c, a[r, c].astype(np.float64)


def _direct_sun(patches, caster, wp, clim, sunny, progress=None):
    """(H, m) direct sun illuminance at the work plane: one shadow ray per point and hour.

    Rays are built in float32 scene coordinates and traced a chunk of hours per task
    on the caster's threads, one Embree call per hour: all its rays share the sun's
    direction (one (1, 3) direction), so only the origins of the points facing the sun
    are gathered. ``progress(fraction)`` after each chunk.
    """
    out = np.zeros((len(clim.hours), len(wp)), dtype=np.float32)
    normal = patches.normal[wp]
    centroid = patches.centroid[wp]
    origin = (centroid + caster.offsets(centroid)[:, None] * normal
              - caster.shift).astype(np.float32)
    sun = clim.sun.astype(np.float32)
    normal_t = normal.T.astype(np.float32)
    step = max(1, _RAY_CHUNK // (4 * len(wp)))

    def trace(s):
        rows = sunny[s:s + step]
        cos = sun[rows] @ normal_t
        found = []
        for h, row in enumerate(rows):
            idx = np.flatnonzero(cos[h] > 0)
            if not len(idx):
                continue
            o = origin if len(idx) == len(wp) else origin[idx]
            lit = caster.trace_local(o, sun[row:row + 1], "OCCLUDED") == -1
            found.append((np.full(int(lit.sum()), row), idx[lit], cos[h, idx[lit]]))
        if not found:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float32)
        return tuple(np.concatenate(a) for a in zip(*found))

    for k, (rows, pp, cos) in enumerate(caster.map(trace, range(0, len(sunny), step))):
        out[rows, pp] = cos * clim.sun_lux[rows]
        if progress is not None:
            progress(min(1.0, (k + 1) * step / max(1, len(sunny))))
    return out
