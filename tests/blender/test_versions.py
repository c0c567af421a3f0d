"""The zip of this platform installs, enables and bakes on each Blender release we support.

Each release runs as the ``bpy`` module of its own venv under ``.venv-versions/`` (made
on first use from the package registry, then reused), with nothing else installed: the
extension's own wheels must supply embreex. ``make test-versions`` runs this module;
docs/install.md gives the cost and the results.
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess

import pytest

from tools import package

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
VENVS = os.path.join(ROOT, ".venv-versions")

# Release -> its Python and the NumPy that Blender bundles with it (the bpy wheels leave
# NumPy unpinned). 4.2.13 is the manifest's blender_version_min; 4.2.0 must refuse.
RELEASES = {"4.2.0": ("3.11", "numpy==1.26.4"), "4.2.13": ("3.11", "numpy==1.26.4"),
            "4.2.23": ("3.11", "numpy==1.26.4"), "5.0.1": ("3.11", "numpy==1.26.4"),
            "5.1.2": ("3.13", "numpy>=2.2")}

_BAKE = """
import sys, bpy
installed = bpy.ops.extensions.package_install_files(
    filepath=sys.argv[1], repo="user_default", enable_on_install=True)
assert installed == {"FINISHED"}, installed
assert "bl_ext.user_default.radiosity" in bpy.context.preferences.addons.keys()
import embreex.rtcore_scene  # the wheel of this Python, not of another
scene = bpy.context.scene  # the startup scene: a cube under a point lamp
assert bpy.ops.radiosity.bake() == {"FINISHED"}
attr = bpy.data.objects["Cube"].data.color_attributes[scene.radiosity.attribute_name]
lit = max(max(d.color[:3]) for d in attr.data)
assert lit > 0, lit
import bl_ext.user_default.radiosity.cli as cli
assert cli.installed_package(cli.__file__) == "bl_ext.user_default.radiosity"
print("VERSION-OK", bpy.app.version_string)
"""

# The farm's path, no checkout: install as `blender --command extension install-file -r
# user_default -e ZIP` does, then, in a fresh session, the batch bake from the extension.
_INSTALL_CLI = """
import sys, bpy
sys.path.append(bpy.utils.system_resource("SCRIPTS", path="addons_core"))
from bl_pkg import bl_extension_cli
sys.exit(bl_extension_cli.cli_extension_handler(
    ["install-file", "-r", "user_default", "-e", sys.argv[1]]))
"""
_BATCH = """
import sys, bpy
bpy.ops.wm.save_as_mainfile(filepath=sys.argv[1])  # the startup scene
import bl_ext.user_default.radiosity.cli as cli
cli.main(["blender", "--", sys.argv[1], "--no-save", "--report", sys.argv[2]]
         + (["--gltf", sys.argv[3]] if len(sys.argv) > 3 else []))
"""


def _python(version):
    """An interpreter of ``version`` (e.g. "3.13"), or None."""
    candidates = [f"python{version}"] + sorted(
        glob.glob(os.path.expanduser(f"~/.pyenv/versions/{version}.*/bin/python{version}")))
    for exe in candidates:
        try:
            ok = subprocess.run([exe, "-c", "import sys; print(sys.version_info[:2])"],
                                capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if ok.returncode == 0 and ok.stdout.strip() == str(tuple(map(int, version.split(".")))):
            return exe
    return None


# A release's venv takes 1.0-1.6 GB (docs/install.md); below this much free disk the
# release is skipped with the figures rather than failing halfway through pip.
NEEDS_FREE = 2.0e9


def _venv(release):
    """The venv of ``bpy==release``, made if absent; its Python's path and whether it was
    made now."""
    home = os.path.join(VENVS, f"bpy-{release}")
    exe, stamp = os.path.join(home, "bin", "python"), os.path.join(home, ".installed")
    if os.path.exists(stamp):
        return exe, False
    python, numpy = RELEASES[release]
    base = _python(python)
    if base is None:
        pytest.skip(f"Blender {release} needs Python {python}, not found")
    os.makedirs(VENVS, exist_ok=True)
    shutil.rmtree(home, ignore_errors=True)  # a venv left half-made by an earlier run
    free = shutil.disk_usage(VENVS).free
    if free < NEEDS_FREE:
        pytest.skip(f"Blender {release}'s bpy venv needs about {NEEDS_FREE / 1e9:.1f} GB "
                    f"of free disk; {free / 1e9:.2f} GB free under {VENVS}")
    subprocess.run([base, "-m", "venv", home], check=True)
    subprocess.run([exe, "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                    "--no-cache-dir", f"bpy=={release}", numpy], check=True)
    open(stamp, "w").close()
    return exe, True


@pytest.fixture(scope="module")
def blender(request):
    """``(release, python)`` of the release in ``request.param``.

    Module scope groups the tests by release, so in CI (``CI`` set) each venv this run
    made is removed once its tests are done: one venv on disk at a time, not five.
    """
    release = request.param
    exe, made = _venv(release)
    yield release, exe
    if made and os.environ.get("CI"):
        shutil.rmtree(os.path.join(VENVS, f"bpy-{release}"), ignore_errors=True)


@pytest.fixture(scope="module")
def zip_path(tmp_path_factory):
    package.fetch_wheels()
    return package.build_zips(package.ADDON, str(tmp_path_factory.mktemp("dist")))[
        package.this_platform()]


def _run(python, script, *args, tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    env.pop("PYTHONPATH", None)  # this checkout must not stand in for the installed zip
    return subprocess.run([python, "-c", script, *args], capture_output=True,
                          text=True, env=env, cwd=str(tmp_path), timeout=600)


@pytest.mark.slow
@pytest.mark.parametrize("blender", [r for r in RELEASES if r != "4.2.0"], indirect=True)
def test_installs_enables_and_bakes(blender, zip_path, tmp_path):
    release, python = blender
    run = _run(python, _BAKE, zip_path, tmp_path=tmp_path)
    assert f"VERSION-OK {release}" in run.stdout, run.stdout[-3000:] + run.stderr[-3000:]


@pytest.mark.slow
@pytest.mark.parametrize("blender", ["4.2.0"], indirect=True)
def test_blender_4_2_0_refuses_the_zip(blender, zip_path, tmp_path):
    """4.2.0's installer would pick the wrong Python's wheel: the manifest turns it away."""
    run = _run(blender[1], _BAKE, zip_path, tmp_path=tmp_path)
    assert "VERSION-OK" not in run.stdout
    assert "4.2.13" in run.stdout + run.stderr, run.stdout[-3000:] + run.stderr[-3000:]


@pytest.mark.slow
@pytest.mark.parametrize("blender", ["4.2.13", "5.1.2"], indirect=True)
def test_batch_bake_from_the_installed_extension(blender, zip_path, tmp_path):
    release, python = blender
    install = _run(python, _INSTALL_CLI, zip_path, tmp_path=tmp_path)
    assert install.returncode == 0, install.stdout[-3000:] + install.stderr[-3000:]
    report, glb = tmp_path / "report.json", tmp_path / "scene.glb"
    # 4.2's bpy module crashes at exit after any glTF export (docs/batch.md): 5.x only.
    gltf = [] if release.startswith("4.2") else [str(glb)]
    run = _run(python, _BATCH, str(tmp_path / "scene.blend"), str(report), *gltf,
               tmp_path=tmp_path)
    assert run.returncode == 0 and report.exists(), run.stdout[-3000:] + run.stderr[-3000:]
    assert not gltf or b"COLOR_0" in glb.read_bytes()


_LAMP_TREE = """
import sys
sys.path.insert(0, sys.argv[1])
import bpy
from radiosity_addon.blender import lighting
bpy.ops.wm.read_factory_settings(use_empty=True)
light = bpy.data.lights.new("Bulb", "POINT")
nodes = lighting._plain_nodes(light.node_tree)
factor, notes = lighting.tree_factor(nodes, "Bulb")
print(bpy.app.version_string, sorted(n["type"] for n in nodes), factor.tolist(), notes)
"""


@pytest.mark.slow
@pytest.mark.parametrize("blender", ["5.1.2"], indirect=True)
def test_blender_5_1_lamps_have_the_default_tree_and_it_is_read(blender, tmp_path):
    """5.1 gives every new lamp an Emission node into the Light Output: read as x1."""
    run = _run(blender[1], _LAMP_TREE, ROOT, tmp_path=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip().splitlines()[-1] == (
        "5.1.2 ['EMISSION', 'OUTPUT_LIGHT'] [1.0, 1.0, 1.0] []")
