"""Write per-patch colours to FLOAT_COLOR colour attributes, all or nothing."""

from __future__ import annotations

import numpy as np

from ..core.settings import attribute_name_problem

DOMAINS = ("POINT", "CORNER")


class ColourAttributeError(ValueError):
    """A colour attribute cannot be written (the message says what to change)."""


def check_name(name):
    """Raise ``ColourAttributeError`` unless ``name`` can name a colour attribute."""
    problem = attribute_name_problem(name)
    if problem:
        raise ColourAttributeError(f"colour attribute {name!r}: {problem}")


def check_writable(ob, name, domain):
    """Raise ``ColourAttributeError`` if ``name`` cannot be written on ``ob`` as asked.

    Checks only: nothing is created or changed, so it can run before any work.
    """
    check_name(name)
    if domain not in DOMAINS:
        raise ColourAttributeError(f"domain must be one of {', '.join(DOMAINS)}, not {domain}")
    mesh = ob.data
    if mesh.library is not None or getattr(mesh, "override_library", None) is not None:
        raise ColourAttributeError(f"{ob.name}: its mesh is linked from a library and is "
                                   "read-only; make it local to bake it")
    existing = mesh.attributes.get(name)
    if existing is not None and (existing.data_type != "FLOAT_COLOR" or existing.domain != domain):
        raise ColourAttributeError(
            f"{ob.name}: an attribute '{name}' already exists as {existing.data_type} on "
            f"{existing.domain}; choose another output name or remove it")



def check_all_writable(obs, name, domain):
    """``check_writable`` for each of ``obs``, before any work."""
    for ob in obs:
        check_writable(ob, name, domain)

def polygon_mapping(mesh):
    """(corner, polygon, polygon area) triples: one patch per polygon."""
    totals = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("loop_total", totals)
    area = np.empty(len(mesh.polygons))
    mesh.polygons.foreach_get("area", area)
    loop_poly = np.repeat(np.arange(len(totals)), totals)
    return np.arange(len(loop_poly)), loop_poly, area[loop_poly]


def per_domain(mesh, values, domain, mapping=None, corner_extra=None):
    """Expand per-patch values (npatch, 3) to the attribute domain's elements.

    ``mapping`` holds (corner, patch, weight) triples (default: one patch per polygon,
    weighted by its area). CORNER: each face corner gets the weighted mean of its
    patches (flat per patch). POINT: the mean over the vertex's corners, each counted
    once, as Blender's own bake to a POINT colour attribute averages them (smooth
    across the faces of one mesh). Corners without a patch (zero-area faces) take
    their vertex's value and do not count in it. ``corner_extra`` (corners, 3),
    optional, is added to each corner's value before the vertex mean (e.g. light
    evaluated at the corner).
    """
    loops, patch, weight = polygon_mapping(mesh) if mapping is None else mapping
    nl, nv = len(mesh.loops), len(mesh.vertices)
    loop_vert = np.empty(nl, dtype=np.int64)
    mesh.loops.foreach_get("vertex_index", loop_vert)
    corner = np.stack([np.bincount(loops, weight * values[patch, c], minlength=nl)
                       for c in range(values.shape[1])], axis=1)
    cw = np.bincount(loops, weight, minlength=nl)
    corner /= np.where(cw > 0, cw, 1.0)[:, None]
    if corner_extra is not None:
        corner += corner_extra
    has = cw > 0
    point = np.stack([np.bincount(loop_vert, has * corner[:, c], minlength=nv)
                      for c in range(values.shape[1])], axis=1)
    pw = np.bincount(loop_vert, has, minlength=nv)
    point /= np.where(pw > 0, pw, 1)[:, None]
    if domain == "POINT":
        return point
    corner[~has] = point[loop_vert[~has]]
    return corner


def write_colors(ob, name, values, domain="POINT", mapping=None, corner_extra=None):
    """Store per-patch RGB ``values`` on ``ob``'s mesh as attribute ``name``.

    ``mapping`` and ``corner_extra`` as in ``per_domain`` (default: ``values`` are per
    polygon). The
    attribute is created if needed and made active for display; attributes of other
    names are not touched.
    """
    if domain not in DOMAINS:
        raise ValueError(f"domain must be one of {DOMAINS}")
    values = np.asarray(values, dtype=np.float64)
    if not np.isfinite(values).all() or (corner_extra is not None
                                         and not np.isfinite(corner_extra).all()):
        raise ColourAttributeError(f"{ob.name}: refusing to write non-finite colours")
    mesh = ob.data
    check_writable(ob, name, domain)
    rgb = per_domain(mesh, values, domain, mapping, corner_extra)
    rgba = np.ones((len(rgb), 4), dtype=np.float32)
    with np.errstate(over="ignore"):
        rgba[:, :3] = rgb
    if not np.isfinite(rgba).all():  # finite in float64, too large for float32
        raise ColourAttributeError(
            f"{ob.name}: colours above {np.finfo(np.float32).max:.3g}, the largest a colour "
            "attribute holds; lower the emission strengths")
    attr = (mesh.color_attributes.get(name)
            or mesh.color_attributes.new(name, "FLOAT_COLOR", domain))
    if attr is None or attr.name != name:  # check_writable should have refused it
        raise ColourAttributeError(f"{ob.name}: Blender could not create the colour "
                                   f"attribute '{name}'")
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


def write_all(obs, name, domain, values):
    """Write attribute ``name`` on every object of ``obs``, all or nothing.

    ``values`` holds one (per-patch values, mapping, corner extra) per object, as
    ``write_colors`` takes them; if any write fails, every object's attribute is put
    back as it was and the error raised again.
    """
    saved = snapshot(obs, name)
    try:
        for ob, (v, mapping, extra) in zip(obs, values):
            write_colors(ob, name, v, domain, mapping, extra)
    except Exception:
        restore(obs, name, saved)
        raise
