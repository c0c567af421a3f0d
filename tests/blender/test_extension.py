"""The built extension zip installs into the bpy module and enables."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

_INSTALL = """
import sys, bpy
r = bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo="user_default",
                                              enable_on_install=True)
assert r == {"FINISHED"}, r
assert "bl_ext.user_default.radiosity" in bpy.context.preferences.addons.keys()
assert hasattr(bpy.types.Scene, "radiosity") and hasattr(bpy.ops.radiosity, "bake")
import embreex.rtcore_scene
bpy.ops.preferences.addon_disable(module="bl_ext.user_default.radiosity")
assert not hasattr(bpy.types.Scene, "radiosity")
print("EXTENSION-OK")
"""


@pytest.mark.slow
def test_package_installs_and_enables(tmp_path):
    out = tmp_path / "dist"
    build = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "package.py"),
                            "--out", str(out)], capture_output=True, text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    zip_path = build.stdout.strip().splitlines()[-1]
    assert zip_path.endswith(".zip") and os.path.exists(zip_path)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    run = subprocess.run([sys.executable, "-c", _INSTALL, zip_path], capture_output=True,
                         text=True, env=env, timeout=300)
    assert "EXTENSION-OK" in run.stdout, run.stdout + run.stderr
