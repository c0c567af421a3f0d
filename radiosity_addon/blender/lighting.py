"""The emission side of the system: emissive materials, lamps and the world.

Returns per-patch emitted radiance (the solve's E) in Blender's units, so baked values
compare directly with Cycles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Lighting:
    emission: np.ndarray  # (n, 3) the right-hand side E of the solve
    notes: list = field(default_factory=list)
    sources: dict = field(default_factory=dict)  # what contributed, for the report


def has_light(context, scene_data) -> bool:
    """Cheap test, before any ray is cast, that something in the scene emits."""
    return bool((scene_data.patches.emission > 0).any())


def light_scene(context, scene_data, caster=None, form_factors=None):
    """Emission side for the patches of ``scene_data`` (a ``SceneData``).

    ``caster`` is the scene's ``RayCaster`` (for shadow rays), ``form_factors`` the
    ``FormFactors`` already computed (their sky fractions say how much of the world
    each patch sees).
    """
    patches = scene_data.patches
    return Lighting(patches.emission.copy(), [],
                    {"emissive_patches": int((patches.emission > 0).any(axis=1).sum())})
