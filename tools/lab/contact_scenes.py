"""Scenes for tuning the near-contact rule (``radiosity_addon/core/contact.py``).

Kept apart from ``accuracy_scenes`` (the benchmark's, used by no tuning):

- ``contact_sun``: a room lit through a window by a sun and a sky; a low bench 1 cm
  above the floor inside the sun patch, a crate 1 cm above the floor across the sun
  patch's edge, a box 2 cm above the crate.
- ``contact_lamps``: a room lit by a ceiling area lamp and a soft point lamp; a low table
  top and two boxes 1 cm above the floor, a box 2 cm above one of them, a cylinder 1 cm
  above the floor (the near-contact rule's cost where lamps light the gaps' edges).
"""

from __future__ import annotations

from .accuracy_scenes import GAP, STACK_GAP, _sun, closed_box, cylinder
from .example_scenes import WHITE, _add_lamp, _add_objects, _set_world, room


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


def contact_lamps_objects(patch_size=0.4):
    colours = {"floor": (0.6, 0.6, 0.6), "ceiling": WHITE, "x0": (0.3, 0.45, 0.7),
               "x1": WHITE, "y0": WHITE, "y1": (0.7, 0.6, 0.4)}
    objects = room((4.5, 3.8, 2.6), patch_size, colours)
    fine = patch_size / 2
    objects.append(closed_box("Slab", (0.6, 2.2, GAP), (1.2, 0.9, 0.12), (0.55, 0.5, 0.45),
                              fine))
    objects.append(closed_box("Chest", (2.8, 0.7, GAP), (0.8, 0.5, 0.6), (0.7, 0.3, 0.25),
                              fine, angle=0.25))
    objects.append(closed_box("OnChest", (2.95, 0.8, GAP + 0.6 + STACK_GAP), (0.4, 0.3, 0.3),
                              (0.8, 0.8, 0.75), fine, angle=0.25))
    objects.append(closed_box("Cube", (3.5, 2.6, GAP), (0.45, 0.45, 0.45), (0.35, 0.6, 0.35),
                              fine))
    objects.append(cylinder("Drum", (1.9, 1.2, GAP), 0.3, 0.7, (0.75, 0.72, 0.6)))
    return objects


def build_contact_lamps(context, patch_size=None):
    collection, meshes = _add_objects(context, "Contact Lamps",
                                      contact_lamps_objects(patch_size or 0.4))
    _add_lamp(collection, "Area", "AREA", (2.0, 1.9, 2.55), energy=200.0, size=1.2,
              size_y=0.8, shape="RECTANGLE", color=(1.0, 0.95, 0.88))
    _add_lamp(collection, "Point", "POINT", (0.7, 0.6, 1.6), energy=90.0,
              shadow_soft_size=0.08, color=(0.95, 0.9, 1.0))
    _set_world(context, (0.0, 0.0, 0.0), 0.0)
    return meshes


SCENES = {"contact_sun": build_contact_sun, "contact_lamps": build_contact_lamps}
