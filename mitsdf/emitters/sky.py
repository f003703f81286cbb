"""The seed's two animated backgrounds as pure Dr.Jit functions of a direction and a time.

Conventions: ``d`` is a unit direction in the sky's own frame, y up; the picture is painted on
the plane tangent to the sky at +z (the "front"), with coordinates uv = (x, y) / z / scale, so a
camera looking along +z sees it centred. Behind the front hemisphere the sky keeps its base
colour. ``time`` is the ray's time (the sensor's shutter); ``speed`` scales it.

Colours (``base``, ``ghost``, ...) may be ``mi.Color3f`` or any spectrum of the variant (the
plugins pass them upsampled at the ray's wavelengths): the pictures only scale, blend and select
them. The one colour made here, the firework's palette, is RGB by construction and goes through
``to_spectrum``.
"""

import drjit as dr
import mitsuba as mi


def smoothstep(e0, e1, x):
    t = dr.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def front_plane(d, scale):
    """uv on the tangent plane at +z, and a weight fading to 0 toward the horizon of +z."""
    z = dr.maximum(d.z, 1e-3)
    uv = mi.Point2f(d.x / z, d.y / z) / scale
    return uv, smoothstep(0.0, 0.2, d.z)


def night_gradient(d, base):
    """Base colour, darker toward the zenith."""
    return base * (0.55 + 0.45 * (1.0 - dr.clip(d.y, 0.0, 1.0)))


def palette(x):
    """Quilez's cosine palette a + b cos(2 pi (x + c)): smooth hue cycling."""
    c = mi.Color3f(0.0, 1.0 / 3.0, 2.0 / 3.0)
    return 0.5 + 0.5 * dr.cos(dr.two_pi * (x + c))


def firework(d, time, scale, speed, petals, intensity, base, to_spectrum=lambda rgb: rgb):
    """A flower of cosines whose petals open and close and whose colour cycles with time."""
    uv, front = front_plane(d, scale)
    tt = time * speed
    r = dr.norm(uv)
    a = dr.atan2(uv.y, uv.x)
    # Petal outline: radius modulated by cos(petals * angle), the flower breathing in time.
    bloom = 0.6 + 0.4 * dr.sin(0.7 * tt)
    edge = 0.55 * bloom * (0.45 + 0.55 * dr.abs(dr.cos(0.5 * petals * a + 0.3 * tt)))
    inside = smoothstep(edge + 0.02, edge - 0.02, r)
    glow = dr.exp(-3.0 * dr.maximum(r - edge, 0.0)) * 0.35
    colour = to_spectrum(palette(0.15 * tt + 0.8 * r))
    sky = night_gradient(d, base)
    flower = colour * intensity * (inside + glow * (1.0 - inside))
    return sky + front * flower


def ghost_sky(d, time, scale, speed, ghost, eyes, clouds, base):
    """A ghost (circle head, box body with a zig-zag hem of triangles, two eyes whose size
    pulses) over sine-wave clouds ("nubes") that rise and fall with time."""
    uv, front = front_plane(d, scale)
    tt = time * speed
    x, y = uv.x, uv.y - 0.05 * dr.sin(1.3 * tt)        # the ghost floats up and down
    head = dr.norm(mi.Point2f(x, y - 0.1)) < 0.3
    saw = dr.abs(x) * 8.0 + tt
    zigzag = 0.06 * dr.abs(saw - 2.0 * dr.floor(0.5 * saw) - 1.0)    # triangles along the hem
    body = (dr.abs(x) < 0.3) & (y < 0.1) & (y > -0.35 + zigzag)
    eye_r = 0.045 + 0.02 * dr.sin(2.0 * tt)
    eye = ((dr.norm(mi.Point2f(dr.abs(x) - 0.11, y - 0.16)) < eye_r))
    cloud_line = (-0.55 + 0.15 * dr.sin(0.8 * tt) + 0.06 * dr.sin(5.0 * uv.x + tt)
                  + 0.03 * dr.sin(11.0 * uv.x - 2.0 * tt))
    cloud = smoothstep(cloud_line + 0.02, cloud_line - 0.02, uv.y)
    sky = night_gradient(d, base)
    picture = dr.select(head | body, ghost, sky)
    picture = dr.select(eye & (head | body), eyes, picture)
    picture = picture * (1.0 - cloud) + clouds * cloud
    return sky * (1.0 - front) + picture * front
