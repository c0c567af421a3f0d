"""Write per-patch colours to FLOAT_COLOR colour attributes, all or nothing."""

from __future__ import annotations

import numpy as np

DOMAINS = ("POINT", "CORNER")


class ColourAttributeError(ValueError):
    """A colour attribute cannot be written (the message says what to change)."""


def check_writable(ob, name, domain):
    """Raise ``ColourAttributeError`` if ``name`` cannot be written on ``ob`` as asked."""
    mesh = ob.data
    if mesh.library is not None or getattr(mesh, "override_library", None) is not None:
        raise ColourAttributeError(f"{ob.name}: its mesh is linked from a library and is read-only; "
                              "make it local to bake it")
    existing = mesh.attributes.get(name)
    if existing is not None and (existing.data_type != "FLOAT_COLOR" or existing.domain != domain):
        raise ColourAttributeError(
            f"{ob.name}: an attribute '{name}' already exists as {existing.data_type} on "
            f"{existing.domain}; choose another output name or remove it")


def _loop_polygons(mesh):
    totals = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("loop_total", totals)
    return np.repeat(np.arange(len(totals)), totals)


def per_domain(mesh, values, domain):
    """Expand per-polygon values (npoly, 3) to the attribute domain's elements.

    POINT: area-weighted average of the polygons around each vertex (smooth across the
    faces of one mesh). CORNER: each face corner gets its polygon's value (flat).
    """
    loop_poly = _loop_polygons(mesh)
    if domain == "CORNER":
        return values[loop_poly]
    loop_vert = np.empty(len(mesh.loops), dtype=np.int64)
    mesh.loops.foreach_get("vertex_index", loop_vert)
    area = np.empty(len(mesh.polygons))
    mesh.polygons.foreach_get("area", area)
    w = area[loop_poly]
    nv = len(mesh.vertices)
    acc = np.stack([np.bincount(loop_vert, w * values[loop_poly, c], minlength=nv)
                    for c in range(values.shape[1])], axis=1)
    wsum = np.bincount(loop_vert, w, minlength=nv)
    return acc / np.where(wsum > 0, wsum, 1.0)[:, None]


def write_colors(ob, name, values, domain="POINT"):
    """Store per-polygon RGB ``values`` on ``ob``'s mesh as attribute ``name``.

    The attribute is created if needed and made active for display; attributes of
    other names are not touched.
    """
    if domain not in DOMAINS:
        raise ValueError(f"domain must be one of {DOMAINS}")
    values = np.asarray(values, dtype=np.float64)
    if not np.isfinite(values).all():
        raise ColourAttributeError(f"{ob.name}: refusing to write non-finite colours")
    mesh = ob.data
    check_writable(ob, name, domain)
    rgb = per_domain(mesh, values, domain)
    rgba = np.ones((len(rgb), 4), dtype=np.float32)
    rgba[:, :3] = rgb
    attr = mesh.color_attributes.get(name) or mesh.color_attributes.new(name, "FLOAT_COLOR", domain)
    attr.data.foreach_set("color", rgba.ravel())
    mesh.color_attributes.active_color = attr
    mesh.update()


def snapshot(objects, name):
    """What ``restore`` needs to undo writes of ``name``: existing data or absence."""
    saved = {}
    for ob in objects:
        attr = ob.data.color_attributes.get(name)
        if attr is None:
            saved[ob.name] = None
        else:
            data = np.empty(len(attr.data) * 4, dtype=np.float32)
            attr.data.foreach_get("color", data)
            saved[ob.name] = data
    return saved


def restore(objects, name, saved):
    """Put ``name`` back as ``snapshot`` found it on every object."""
    for ob in objects:
        if ob.name not in saved:
            continue
        attr = ob.data.color_attributes.get(name)
        if saved[ob.name] is None:
            if attr is not None:
                ob.data.color_attributes.remove(attr)
        elif attr is not None and len(attr.data) * 4 == len(saved[ob.name]):
            attr.data.foreach_set("color", saved[ob.name])
