"""Radiosity: diffuse global illumination baked into colour attributes.

``radiosity_addon.core`` is a plain Python library (NumPy + embreex, no bpy);
``radiosity_addon.blender`` is the Blender glue, imported only when Blender
registers the extension.
"""


def register():
    from .blender import register as _register
    _register()


def unregister():
    from .blender import unregister as _unregister
    _unregister()
