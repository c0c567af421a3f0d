"""The bake itself, shared by the operators, the panel and the batch scripts.

Everything is computed before anything is written, and writes are undone if one
fails, so on error or cancel the scene is as it was.
"""

from __future__ import annotations

import time

import numpy as np

from ..core import formfactors
from ..core.ffcache import cached_form_factors
from ..core.raycast import RayCaster
from ..core.solvers import solve
from ..core.system import RadiositySystem
from . import attributes
from .lighting import has_light, light_scene
from .scene_read import SceneReadError, read_scene


class BakeError(RuntimeError):
    """The bake stopped; the message is meant for the user."""


def _settings_dict(settings):
    keys = ("method", "tolerance", "max_iterations", "rays_per_patch", "attribute_name",
            "domain", "seed")
    return {k: getattr(settings, k) for k in keys}


def bake(context, objects, settings, progress=None):
    """Bake radiosity of ``objects`` into their colour attribute; return the report dict.

    Parameters
    ----------
    context : bpy.types.Context
    objects : list of mesh objects
    settings : the scene's ``RadiositySettings`` (or anything with the same attributes)
    progress : callable(phase: str, fraction: float), optional
        May raise ``core.solvers.Cancelled`` to stop; nothing is written then.
    """
    say = progress or (lambda phase, fraction: None)
    seconds = {}
    t_total = t = time.perf_counter()
    say("read scene", 0.0)
    try:
        scene = read_scene(context, objects)
    except (SceneReadError, ValueError) as exc:
        raise BakeError(str(exc)) from exc
    patches = scene.patches
    if not has_light(context, scene):
        raise BakeError("nothing emits light: add a lamp or give a material emission "
                        "(strength > 0) before baking")
    for ob in objects:
        try:
            attributes.check_writable(ob, settings.attribute_name, settings.domain)
        except attributes.ColourAttributeError as exc:
            raise BakeError(str(exc)) from exc
    seconds["read_scene"] = time.perf_counter() - t

    t = time.perf_counter()
    caster = RayCaster(patches.vertices, patches.triangles)
    ff, cache_hit = cached_form_factors(
        patches, lambda: formfactors.shoot(patches, settings.rays_per_patch, seed=settings.seed,
                                           caster=caster,
                                           progress=lambda f: say("form factors", f)))
    seconds["form_factors"] = time.perf_counter() - t

    t = time.perf_counter()
    lighting = light_scene(context, scene, caster=caster, form_factors=ff)
    seconds["lighting"] = time.perf_counter() - t

    t = time.perf_counter()
    system = RadiositySystem(ff, patches.rho, lighting.emission, patches.area)
    last = {"n": 0}

    def on_record(rec):
        last["n"] += 1
        say("solve", min(1.0, last["n"] / max(1, settings.max_iterations)))

    result = solve(system, settings.method, tol=settings.tolerance,
                   maxiter=settings.max_iterations, callback=on_record)
    seconds["solve"] = time.perf_counter() - t
    if not np.isfinite(result.B).all():
        raise BakeError(f"the solve produced non-finite values: {result.message}")

    t = time.perf_counter()
    say("write colours", 0.0)
    baked = [ob for ob in objects if any(p.name == ob.name for p in scene.objects)]
    saved = attributes.snapshot(baked, settings.attribute_name)
    try:
        for placed in scene.objects:
            ob = context.scene.objects[placed.name]
            values = result.B[placed.first_patch:placed.first_patch + placed.polygons]
            attributes.write_colors(ob, settings.attribute_name, values, settings.domain)
    except Exception:
        attributes.restore(baked, settings.attribute_name, saved)
        raise
    seconds["write_colours"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - t_total
    return {
        "settings": _settings_dict(settings),
        "patches": patches.n,
        "objects": [p.name for p in scene.objects],
        "rays": ff.stats["rays"],
        "form_factors": {**{k: v for k, v in ff.stats.items() if k != "seconds"},
                         "cache_hit": cache_hit},
        "lighting": lighting.sources,
        "method": result.method,
        "iterations": result.iterations,
        "converged": result.converged,
        "message": result.message,
        "seconds": seconds,
        "history": result.history,
        "notes": scene.notes + lighting.notes,
    }
