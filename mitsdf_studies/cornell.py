"""The Cornell-like box the path-tracing tests and the bench share: rectangles, a rectangle
area light, a rough-gold sphere, a glass sphere and a cube, as native shapes or as their SDF
stand-ins (``sdf_sphere``, ``sdf_box``). Scene dicts for ``mi.load_dict``."""

import mitsuba as mi

T = mi.ScalarTransform4f


def rgb(*v):
    return {"type": "rgb", "value": list(v) if len(v) == 3 else [v[0]] * 3}


def diffuse(*v):
    return {"type": "diffuse", "reflectance": rgb(*v)}


def sensor(origin, target, size=32, fov=40):
    return {"type": "perspective", "fov": fov, "to_world": T().look_at(origin, target, [0, 1, 0]),
            "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"}}}


def wall(to_world, bsdf):
    return {"type": "rectangle", "to_world": to_world, "bsdf": bsdf}


ROUGH_METAL = {"type": "roughconductor", "material": "Au", "alpha": 0.2}
GLASS = {"type": "dielectric", "int_ior": 1.5}
METAL_BALL = ([-0.5, 0.4, -0.3], 0.4)
GLASS_BALL = ([0.05, 0.3, 0.45], 0.3)
CUBE = T().translate([0.5, 0.3, -0.45]).rotate([0, 1, 0], 20).scale(0.3)


def cornell_box(sdf, integrator, light=True, size=32):
    d = {"type": "scene", "integrator": integrator,
         "sensor": sensor([0, 1, 3.6], [0, 1, 0], size=size),
         "floor": wall(T().rotate([1, 0, 0], -90), diffuse(0.7)),
         "ceiling": wall(T().translate([0, 2, 0]).rotate([1, 0, 0], 90), diffuse(0.7)),
         "back": wall(T().translate([0, 1, -1]), diffuse(0.7)),
         "left": wall(T().translate([-1, 1, 0]).rotate([0, 1, 0], 90), diffuse(0.6, 0.1, 0.1)),
         "right": wall(T().translate([1, 1, 0]).rotate([0, 1, 0], -90), diffuse(0.1, 0.6, 0.1))}
    if light:
        d["light"] = {"type": "rectangle",
                      "to_world": T().translate([0, 1.98, 0]).rotate([1, 0, 0], 90).scale(0.35),
                      "emitter": {"type": "area", "radiance": rgb(12.0)}}
    if sdf:
        d["metal"] = {"type": "sdf_sphere", "center": METAL_BALL[0], "radius": METAL_BALL[1],
                      "bsdf": ROUGH_METAL}
        # Undistorted: in closed form, exits of rays that start inside (refraction) included.
        d["glass"] = {"type": "sdf_sphere", "center": GLASS_BALL[0], "radius": GLASS_BALL[1],
                      "bsdf": GLASS}
        d["cube"] = {"type": "sdf_box", "half_extents": [1.0, 1.0, 1.0], "to_world": CUBE,
                     "bsdf": diffuse(0.6, 0.6, 0.3)}
    else:
        d["metal"] = {"type": "sphere", "center": METAL_BALL[0], "radius": METAL_BALL[1],
                      "bsdf": ROUGH_METAL}
        d["glass"] = {"type": "sphere", "center": GLASS_BALL[0], "radius": GLASS_BALL[1],
                      "bsdf": GLASS}
        d["cube"] = {"type": "cube", "to_world": CUBE, "bsdf": diffuse(0.6, 0.6, 0.3)}
    return d
