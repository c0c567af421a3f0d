"""A building seen from outside, for both sides of a surface (``core.backsides``).

The building is the box [0, 4] x [0, 4] x [0, 3] m standing on a 16 x 16 m ground (which
is also its floor); its walls and roof are single planes facing inwards, as a building
modelled for its interior is, and its south wall (y = 0) has a window (x in [1, 3], z in
[1.2, 2.4]). Under the window, outside, a shading device (a slab 3 m wide, 1 m deep and
0.1 m thick, its top 1.1 m above the ground) stands against the wall. ``thick=True``
makes the south wall a 0.2 m slab with its outer face still at y = 0, closed but for its
bottom on the ground: two-sided by construction. A sun from the south-south-east, 35
degrees high, and a uniform sky light it. Nothing is coplanar with anything else.
"""

from __future__ import annotations

import numpy as np

from radiosity_addon.core import pipeline
from radiosity_addon.core.lamps import Lamp
from tools.lab import refine_scenes
from tools.lab.cornell import SceneObject, grid, merge

GROUND, WALL, DEVICE = (0.3, 0.3, 0.3), (0.7, 0.7, 0.7), (0.6, 0.6, 0.6)
SKY = (0.25, 0.3, 0.4)  # uniform world radiance, W/m^2/sr
SUN_STRENGTH = 3.0  # W/m^2
_ELEVATION, _AZIMUTH = np.radians(35.0), np.radians(20.0)  # azimuth east of south
# The direction the sun's light travels.
SUN_DIRECTION = -np.array([np.sin(_AZIMUTH) * np.cos(_ELEVATION),
                           -np.cos(_AZIMUTH) * np.cos(_ELEVATION), np.sin(_ELEVATION)])
WINDOW = (1.0, 3.0, 1.2, 2.4)  # x0, x1, z0, z1
DEVICE_BOX = ((0.5, -1.0, 1.0), (3.5, 0.0, 1.1))  # lo, hi


def rect(axis, value, lo, hi, facing, patch_size):
    """(vertices, faces) of the rectangle ``axis = value``, bounds ``lo``, ``hi`` along the
    other two axes (in axis order), facing ``facing`` (+1 / -1) along ``axis``."""
    a, b = [k for k in range(3) if k != axis]
    c = np.zeros((4, 3))
    c[:, axis] = value
    c[:, a] = [lo[0], hi[0], hi[0], lo[0]]
    c[:, b] = [lo[1], lo[1], hi[1], hi[1]]
    if np.cross(c[1] - c[0], c[3] - c[0])[axis] * facing < 0:
        c = c[::-1]
    return grid(c, patch_size)


def _south_pieces(y, facing, ps):
    x0, x1, z0, z1 = WINDOW
    return [rect(1, y, lo, hi, facing, ps) for lo, hi in
            (((0, 0), (4, z0)), ((0, z1), (4, 3)), ((0, z0), (x0, z1)), ((x1, z0), (4, z1)))]


def building_objects(patch_size=0.25, thick=False):
    """The scene as ``SceneObject`` s (faces about ``patch_size`` m, the ground's twice)."""
    ps, t = patch_size, 0.2 if thick else 0.0
    objects = [SceneObject("Ground", *rect(2, 0.0, (-6, -8), (10, 8), 1, 2 * ps), GROUND)]
    if thick:
        x0, x1, z0, z1 = WINDOW
        parts = _south_pieces(0.0, -1, ps) + _south_pieces(t, 1, ps) + [
            rect(2, z0, (x0, 0), (x1, t), 1, ps), rect(2, z1, (x0, 0), (x1, t), -1, ps),
            rect(0, x0, (0, z0), (t, z1), 1, ps), rect(0, x1, (0, z0), (t, z1), -1, ps),
            rect(0, 0.0, (0, 0), (t, 3), -1, ps), rect(0, 4.0, (0, 0), (t, 3), 1, ps),
            rect(2, 3.0, (0, 0), (4, t), 1, ps)]
    else:
        parts = _south_pieces(0.0, 1, ps)
    objects.append(SceneObject("SouthWall", *merge(parts), WALL))
    walls = {"NorthWall": rect(1, 4.0, (0, 0), (4, 3), -1, ps),
             "WestWall": rect(0, 0.0, (t, 0), (4, 3), 1, ps),
             "EastWall": rect(0, 4.0, (t, 0), (4, 3), -1, ps),
             "Roof": rect(2, 3.0, (0, t), (4, 4), -1, ps)}
    objects += [SceneObject(name, *vf, WALL) for name, vf in walls.items()]
    (ax, ay, az), (bx, by, bz) = DEVICE_BOX
    objects.append(SceneObject("DeviceTop", *rect(2, bz, (ax, ay), (bx, by), 1, ps), DEVICE))
    sides = [rect(2, az, (ax, ay), (bx, by), -1, ps), rect(1, ay, (ax, az), (bx, bz), -1, ps),
             rect(0, ax, (ay, az), (by, bz), -1, ps), rect(0, bx, (ay, az), (by, bz), 1, ps)]
    objects.append(SceneObject("Device", *merge(sides), DEVICE))
    return objects


def light():
    """The sun and the sky, as the core bake takes them."""
    sun = Lamp("SUN", (1.0, 1.0, 1.0), SUN_STRENGTH, direction=SUN_DIRECTION,
               angle=np.radians(0.526))
    return pipeline.Light([sun], np.array(SKY))


def device_light(thick, settings, *, patch_size=0.25, both_sides=True):
    """One bake: ({object name: area-weighted mean of its written corner values (3,)},
    the number of patches solved for). ``both_sides=False`` bakes as before back sides
    existed (every back absorbs)."""
    from radiosity_addon.core.backsides import with_back_sides

    objects = building_objects(patch_size, thick)
    patches, meshes = refine_scenes.scene(objects)
    if not both_sides:  # back sides decided: none
        patches = with_back_sides(patches, [])
    lt = light()
    g = pipeline.form_factors(patches, settings)
    em = pipeline.emission(g.patches, g.form_factors, g.caster, lt,
                           samples=settings.lamp_samples(), seed=settings.seed)
    sys_ = pipeline.system(g.patches, g.form_factors, em)
    sol = pipeline.solve(sys_, em.Le, settings)
    vl = pipeline.vertex_direct(g.patches, meshes, g, lt, settings)
    vl = pipeline.vertex_gather(g.patches, vl, g, lt, sol, settings)
    out = {}
    for c in pipeline.colours(g.patches, meshes, g, sys_, em, sol, vl, settings):
        C, w = pipeline.written_corners([c])
        out[c.name] = np.average(C, axis=0, weights=w)
    return out, g.patches.n


def build(context, patch_size=None, thick=False):
    """The scene as Blender objects with its sun and world; returns the meshes."""
    import bpy
    from mathutils import Vector

    from tools.lab.blender_scenes import add_scene_objects, new_collection

    name = "Thick Wall" if thick else "Single-Plane Walls"
    collection = new_collection(context, name)
    meshes = add_scene_objects(collection, building_objects(patch_size or 0.25, thick),
                               lambda _, count: f"{name} {count}")
    sun = bpy.data.lights.new("Sun", "SUN")
    sun.energy, sun.angle = SUN_STRENGTH, np.radians(0.526)
    ob = bpy.data.objects.new("Sun", sun)
    ob.location = (2.0, -6.0, 6.0)
    ob.rotation_euler = Vector(SUN_DIRECTION).to_track_quat("-Z", "Y").to_euler()
    collection.objects.link(ob)
    world = context.scene.world or bpy.data.worlds.new("World")
    context.scene.world = world
    if world.node_tree is None:
        world.use_nodes = True
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (*SKY, 1.0)
    bg.inputs["Strength"].default_value = 1.0
    return meshes


def closed_scenes_corners(path):
    """Write to ``path`` (.npz) the corner values the core bake writes on closed scenes
    (the Cornell box, the window room, the floor and box, the window-table room) with a
    point lamp and a world, 128 rays, shooting: run at two commits, they must be equal.
    Uses only what commit da41743 has, so it runs in a checkout of it too."""
    from radiosity_addon.core.settings import BakeSettings
    from tools.lab import accuracy_scenes, cornell, window_room

    settings = BakeSettings(rays_per_patch=128, estimator="shooting")
    lamp = Lamp("POINT", (1.0, 1.0, 1.0), 400.0, position=(0.28, -0.28, 0.4), radius=0.05)
    lt = pipeline.Light([lamp], np.array([0.1, 0.1, 0.1]))
    cases = {"cornell": cornell.cornell_box(0.1), "window_room": window_room.window_room(0.5),
             "floor_and_box": refine_scenes.floor_and_box(),
             "window_table": accuracy_scenes.window_table_objects(0.5)}
    np.savez(path, **{name: refine_scenes.bake(*refine_scenes.scene(objects), lt, settings)[0]
                      for name, objects in cases.items()})


def save_blend(path, thick=False, patch_size=0.25):
    """Write the scene to a new .blend at ``path`` (for ``compare_cycles.py --scene``)."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    build(bpy.context, patch_size, thick)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def table(settings, patch_size=0.25):
    """Markdown rows: the shading device's written light (mean of its corners' RGB) under
    the single-plane wall without and with back patches and under the thick wall."""
    runs = {"single-plane, backs absorb (as before)": (False, False),
            "single-plane, back patches": (False, True), "thick wall": (True, True)}
    light_of = {k: device_light(thick, settings, patch_size=patch_size, both_sides=both)
                for k, (thick, both) in runs.items()}
    ref = light_of["thick wall"][0]
    rows = ["| wall | patches | device top | vs thick | device's other faces | vs thick |",
            "|---|---|---|---|---|---|"]
    for k, (out, n) in light_of.items():
        top, rest = out["DeviceTop"].mean(), out["Device"].mean()
        rows.append(f"| {k} | {n} | {top:.4f} | {100 * (top / ref['DeviceTop'].mean() - 1):+.1f}% "
                    f"| {rest:.4f} | {100 * (rest / ref['Device'].mean() - 1):+.1f}% |")
    return "\n".join(rows)
