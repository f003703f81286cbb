"""Never silent about an integrator that cannot see SDF shapes (issue 19): ``mitsdf render``
refuses such a scene, naming the integrator and the shapes; from Python, ``mi.render`` warns
once per scene (``mitsdf.trace.integrator_check``). Also what an ``aov`` integrator around a mitsdf
integrator does: its nested image is right, its own channels miss the SDF shapes."""

import mitsuba as mi
import numpy as np
import pytest

import mitsdf
from mitsdf.app import cli
from mitsdf.trace import integrator_check

T = mi.ScalarTransform4f


def scene_dict(integrator, sdf=True):
    return {"type": "scene", "integrator": integrator,
            "sensor": {"type": "perspective", "to_world": T().look_at([0, 0, -4], [0, 0, 0], [0, 1, 0]),
                       "film": {"type": "hdrfilm", "width": 8, "height": 8}},
            "ball": {"type": "sdf_sphere" if sdf else "sphere"}, "sky": {"type": "constant"}}


@pytest.fixture
def logged(monkeypatch):
    """The mitsdf warnings logged through mi.Log."""
    seen = []
    real = mi.Log

    def log(level, message):
        if message.startswith("mitsdf:"):
            seen.append((level, message))
        else:
            real(level, message)
    monkeypatch.setattr(mi, "Log", log)
    return seen


@pytest.mark.parametrize("kind", ["path", "direct", "aov"])
def test01_python_render_warns_once_per_scene(logged, kind):
    integrator = ({"type": "aov", "aovs": "dd:depth", "img": {"type": "sdf_path"}}
                  if kind == "aov" else {"type": kind})
    scene = mi.load_dict(scene_dict(integrator))
    mi.render(scene, spp=1)
    mi.render(scene, spp=1)
    assert len(logged) == 1
    level, message = logged[0]
    assert level == mi.LogLevel.Warn
    assert "ball" in message and "sdf_path" in message and "sdf_phong" in message
    assert ("aov's own channels (dd.T" in message) if kind == "aov" else (
        {"path": "PathIntegrator", "direct": "DirectIntegrator"}[kind] in message)
    other = mi.load_dict(scene_dict(integrator))      # another scene: warned about too
    mi.render(other, spp=1)
    assert len(logged) == 2


def test01b_a_scene_without_an_integrator_is_told_which_to_give(logged):
    """Mitsuba refuses to render a scene without an integrator; the warning before it says
    what to give (it said "no integrator cannot see SDF shapes")."""
    d = scene_dict(None)
    del d["integrator"]
    scene = mi.load_dict(d)
    with pytest.raises(Exception, match="No integrator specified"):
        mi.render(scene, spp=1)
    assert len(logged) == 1, logged
    message = logged[0][1]
    assert message.startswith("mitsdf: the scene has no integrator") and "ball" in message
    assert "sdf_path" in message and "sdf_phong" in message and "cannot see" not in message


def test02_no_warning_where_nothing_is_blind(logged):
    for integrator, sdf in (({"type": "sdf_path"}, True), ({"type": "sdf_phong"}, True),
                            ({"type": "path"}, False)):
        mi.render(mi.load_dict(scene_dict(integrator, sdf)), spp=1)
    assert logged == []
    # The integrator passed to mi.render is the one checked.
    scene = mi.load_dict(scene_dict({"type": "sdf_path"}))
    mi.render(scene, integrator=mi.load_dict({"type": "path"}), spp=1)
    assert len(logged) == 1 and "PathIntegrator" in logged[0][1]


def test03_aov_around_a_mitsdf_integrator_renders_its_image_not_its_channels():
    """The measured behaviour behind the rule: the nested sdf_path's channels equal sdf_path
    alone, and aov's own depth misses the sphere (0 where sdf_phong's depth AOV sees it)."""
    plain = np.array(mi.render(mi.load_dict(scene_dict({"type": "sdf_path"})), spp=4))
    wrapped = np.array(mi.render(mi.load_dict(scene_dict(
        {"type": "aov", "aovs": "dd:depth", "img": {"type": "sdf_path"}})), spp=4))
    assert np.allclose(wrapped[..., :3], plain, atol=1e-6)
    assert plain[4, 4].max() < 0.99                      # the sphere is there, darker than the sky
    assert wrapped.shape[-1] == 4                         # R, G, B of the nested image, depth
    assert np.all(wrapped[..., 3] == 0)                   # aov's depth: no hit anywhere
    phong = np.array(mi.render(mi.load_dict(scene_dict({"type": "sdf_phong", "aovs": "depth"})),
                               spp=1))
    # sdf_phong's depth sees the unit sphere 4 away: t from 3 (on axis) up, off-axis pixels.
    assert 3.0 <= phong[4, 4, -1] < 3.1


@pytest.mark.parametrize("integrator", ['<integrator type="path"/>',
                                        '<integrator type="direct"/>',
                                        '<integrator type="aov"><string name="aovs" '
                                        'value="dd:depth"/><integrator type="sdf_path"/>'
                                        '</integrator>'])
def test04_cli_refuses(tmp_path, capsys, integrator):
    path = tmp_path / "scene.xml"
    path.write_text(f'<scene version="3.0.0">{integrator}<shape type="sdf_sphere" id="ball"/>'
                    '<shape type="sdf_box" id="crate"/></scene>')
    out = tmp_path / "out.png"
    assert cli.main(["render", str(path), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "cannot see SDF shapes (ball, crate)" in err and "use sdf_path" in err
    assert "mitsdf render --bake STEP" in err   # the other way
    assert not out.exists()


def test05_cli_renders_native_scenes_under_path(tmp_path):
    path = tmp_path / "scene.xml"
    path.write_text('<scene version="3.0.0"><integrator type="path"/><shape type="sphere"/>'
                    '<sensor type="perspective"><film type="hdrfilm"><integer name="width" '
                    'value="8"/><integer name="height" value="8"/></film></sensor></scene>')
    assert cli.main(["render", str(path), "-o", str(tmp_path / "o.png"), "--quiet"]) == 0


def test06_the_hook_is_installed_once_and_keeps_mitsubas_signature():
    assert getattr(mi.render, "_mitsdf_checked", False)
    before = mi.render
    mitsdf.trace.integrator_check.install()
    assert mi.render is before
    assert mi.render.__wrapped__.__name__ == "render"
    assert integrator_check.blind_part(mi.load_dict({"type": "sdf_phong"})) is None


def test07_cli_names_unnamed_shapes_by_plugin_and_index(tmp_path, capsys):
    """Shapes without an id (issue 26): named by plugin and index among that plugin's unnamed
    shapes, after the named ones (it said "cannot see SDF shapes ()")."""
    path = tmp_path / "scene.xml"
    path.write_text('<scene version="3.0.0"><integrator type="path"/><shape type="sdf_sphere"/>'
                    '<shape type="sdf_box"/><shape type="sdf_sphere"/>'
                    '<shape type="sdf_torus" id="ring"/><shape type="sphere"/></scene>')
    assert cli.main(["render", str(path), "-o", str(tmp_path / "o.png"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "cannot see SDF shapes (ring, sdf_sphere #0, sdf_box #0, sdf_sphere #1)" in err
