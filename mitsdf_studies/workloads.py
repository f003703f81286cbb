"""The bench's workloads: the scenes it times and their accuracy references (a sphere lit by
a sun, with Mitsuba's analytic sphere and sdfgrid as peers; the gallery's showcase; a grazing
plane), shared by the studies that time them (``bench``, ``frozen``)."""

import os
from importlib.resources import as_file, files

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.trace.tracer import TracerSettings
from mitsdf_studies.rays import hits_and_steps
from mitsdf_studies.reference import plane_t, sphere_clear, sphere_t

# The full scene is the gallery's showcase, shipped with this package (scenes/showcase.xml and
# the stage it includes): the study runs from any install and any working directory.
SCENES = files("mitsdf_studies") / "scenes"
ACCURATE = dict(epsilon=1e-6, max_steps=4096, newton_steps=3)
SPHERE_CAM = dict(origin=[0, 0.4, -4.0], target=[0, 0, 0], fov=40.0)
LIGHT = dict(direction=[-0.4, -1.0, 0.6], irradiance=3.0)
ALBEDO = [0.7, 0.3, 0.2]


def T():
    return mi.ScalarTransform4f()


def sensor(width, height, origin, target, fov):
    return {"type": "perspective", "fov": fov,
            "to_world": T().look_at(origin=origin, target=target, up=[0, 1, 0]),
            "sampler": {"type": "independent", "sample_count": 1},
            "film": {"type": "hdrfilm", "width": width, "height": height,
                     "rfilter": {"type": "box"}}}


def sphere_grid(n):
    """Mitsuba's sdfgrid of the unit sphere: values at the corners of an n^3 grid on [0,1]^3
    mapped to [-1.25, 1.25]^3, in the grid's own units."""
    x = np.arange(n) / (n - 1)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    sdf = np.sqrt((X - 0.5) ** 2 + (Y - 0.5) ** 2 + (Z - 0.5) ** 2) - 0.4
    return mi.TensorXf(np.ascontiguousarray(sdf.transpose(2, 1, 0))[..., None].astype(np.float32))


def sphere_workload(kind, res, shadows="none"):
    """One sphere lit by a sun: ``kind`` "sdf", "analytic" or "gridN" (Mitsuba's sdfgrid at
    N^3); ``shadows`` the sdf_phong look ("soft" is its default)."""
    shape = {"sdf": {"type": "sdf_sphere"}, "analytic": {"type": "sphere"}}.get(kind)
    if shape is None:
        n = int(kind[4:])
        shape = {"type": "sdfgrid", "grid": sphere_grid(n),
                 "to_world": T().scale(2.5).translate([-0.5, -0.5, -0.5])}
    shape["bsdf"] = {"type": "diffuse", "reflectance": {"type": "rgb", "value": ALBEDO}}
    scene = mi.load_dict({"type": "scene", "sensor": sensor(res, res, **SPHERE_CAM),
                          "sun": {"type": "directional", "direction": LIGHT["direction"],
                                  "irradiance": {"type": "rgb", "value": LIGHT["irradiance"]}},
                          "s": shape})
    return Workload(f"sphere:{kind}", scene, dict(shadows=shadows), reference="sphere")


def showcase_xml():
    return (SCENES / "showcase.xml").read_text()


def load_showcase(xml, width, height):
    """The showcase's XML text (or a variant of it), its include resolved in the package."""
    with as_file(SCENES) as scenes:
        stage = os.path.join(scenes, "include", "stage.xml")
        return mi.load_string(xml.replace('"include/stage.xml"', f'"{stage}"'),
                              width=str(width), height=str(height), spp="1")


def full_scene_workload(width, height):
    scene = load_showcase(showcase_xml(), width, height)
    return Workload("full scene", scene, dict(shadows="soft", shadow_k=8.0, fog_density=2e-4,
                                              ambient=[0.08, 0.08, 0.1]), reference="accurate")


def grazing_workload(width, height, distorted=True):
    plane = {"type": "sdf_plane", "offset": 0.0}
    if distorted:
        plane.update(distort_alpha=6.0, distort_beta=0.05, distort_axes="y")
    pitch = np.radians(5.5)
    cam = dict(origin=[0, 1.0, 0], target=[0, 1.0 - np.tan(pitch) * 10, 10], fov=60.0)
    scene = mi.load_dict({"type": "scene", "sensor": sensor(width, height, **cam),
                          "sun": {"type": "directional", "direction": LIGHT["direction"],
                                  "irradiance": {"type": "rgb", "value": LIGHT["irradiance"]}},
                          "floor": plane})
    name = "grazing plane (distorted)" if distorted else "grazing plane"
    return Workload(name, scene, dict(shadows="none"),
                    reference="accurate" if distorted else "plane")


class Workload:
    def __init__(self, name, scene, look, reference):
        self.name, self.scene, self.look, self.reference = name, scene, look, reference
        self.rays = primary_rays(scene)
        self._ref = None

    def integrator(self, settings, aovs=""):
        props = {"type": "sdf_phong", "aovs": aovs}
        for k, v in self.look.items():
            props[k] = {"type": "rgb", "value": v} if k == "ambient" else v
        if "ambient" not in self.look:
            props["ambient"] = {"type": "rgb", "value": 0.05}
        props.update({k: v for k, v in vars(settings).items()})
        return mi.load_dict(props)

    def reference_hits(self):
        if self._ref is None:
            o, d = self.rays
            if self.reference == "sphere":
                self._ref = sphere_hits(o, d)
            elif self.reference == "plane":
                self._ref = plane_hits(o, d)
            else:
                self._ref = accurate_hits(self.scene, o, d, TracerSettings(**ACCURATE))
        return self._ref


def primary_rays(scene):
    """Rays through pixel centres, as float64 arrays."""
    s = scene.sensors()[0]
    w, h = (int(v) for v in s.film().crop_size())
    idx = dr.arange(mi.UInt32, w * h)
    pos = mi.Vector2f(mi.Float(idx % w) + 0.5, mi.Float(idx // w) + 0.5) / mi.Vector2f(w, h)
    ray, _ = s.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5))
    o = np.stack([np.array(c, np.float64) for c in (ray.o.x, ray.o.y, ray.o.z)], 1)
    d = np.stack([np.array(c, np.float64) for c in (ray.d.x, ray.d.y, ray.d.z)], 1)
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


def sphere_hits(o, d):
    """The unit sphere's float64 closed form (the extremes study's), its normals and the rays
    whose closest approach is clear of the surface."""
    t = sphere_t(o, d, np.zeros(3), 1.0)
    n = o + np.nan_to_num(t, posinf=0)[:, None] * d
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    return t, n, sphere_clear(o, d, np.zeros(3), 1.0)


def plane_hits(o, d):
    t = plane_t(o, d, [0.0, 1.0, 0.0], 0.0)
    return t, np.tile([0.0, 1.0, 0.0], (len(o), 1)), np.ones(len(o), bool)


def accurate_hits(scene, o, d, settings):
    """mitsdf itself at high-accuracy settings: a convergence reference, every ray counted."""
    t, n, _ = hits_and_steps(scene, o, d, settings)
    return t, n, np.ones(len(o), bool)
