"""Scenes for tuning the near-contact rule (``radiosity_addon/core/contact.py``).

Kept apart from ``accuracy_scenes`` (the benchmark's, used by no tuning):

- ``contact_sun``: a room lit through a window by a sun and a sky; a low bench 1 cm
  above the floor inside the sun patch, a crate 1 cm above the floor across the sun
  patch's edge, a box 2 cm above the crate.
"""

from __future__ import annotations

from .accuracy_scenes import GAP, STACK_GAP, _sun, closed_box
from .example_scenes import WHITE, _add_objects, _set_world, room


def contact_sun_objects(patch_size=0.3):
    colours = {"floor": (0.55, 0.5, 0.45), "ceiling": WHITE, "x0": WHITE, "x1": WHITE,
               "y0": WHITE, "y1": (0.5, 0.3, 0.25)}
    objects = room((4.0, 3.5, 2.6), patch_size, colours, window=((1.2, 0.8), (2.8, 1.8)))
    fine = patch_size / 2
    objects.append(closed_box("Bench", (1.6, 1.3, GAP), (0.8, 0.5, 0.3), (0.6, 0.6, 0.6),
                              fine))
    objects.append(closed_box("Crate", (2.6, 1.5, GAP), (0.4, 0.4, 0.4), (0.5, 0.4, 0.3),
                              fine))
    objects.append(closed_box("OnCrate", (2.65, 1.55, GAP + 0.4 + STACK_GAP), (0.3, 0.3, 0.2),
                              (0.3, 0.4, 0.6), fine))
    return objects


def build_contact_sun(context, patch_size=None):
    collection, meshes = _add_objects(context, "Contact Sun",
                                      contact_sun_objects(patch_size or 0.3))
    _sun(collection, 40.0, 0.0)
    _set_world(context, (0.4, 0.55, 0.9), 0.8)
    return meshes


SCENES = {"contact_sun": build_contact_sun}
