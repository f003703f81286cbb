"""ProceduralSky: the base of the procedural background emitters (not a plugin itself).

An infinite (environment) emitter: ``scene.environment()`` returns it, missed rays see it, and
it implements the sampling interface (uniform directions, pdf 1 / 4 pi) so that Mitsuba's own
``path`` integrator can light a scene with it. Its picture follows ``ray.time``, set by the
sensor's shutter (``shutter_open`` / ``shutter_close``).

The pictures are painted in RGB. In spectral variants the colour parameters are upsampled as
Mitsuba upsamples an emitter's ``<rgb>`` (sRGB model times D65) at each ray's wavelengths, a
colour computed per ray (the firework's palette) is written on the three upsampled primaries,
and ``sample_wavelengths`` samples D65 as Mitsuba's ``envmap`` does; in mono variants the
radiance is the picture's luminance.

Parameters common to the skies:

=============== ========= ===================================================
``to_world``    transform orientation of the sky (identity: picture at +z, y up)
``scale``       float     size of the picture, > 0 (1)
``speed``       float     animation speed: the picture at time t is that of speed * t (1)
``base_color``  rgb       night-sky colour behind the picture (0.02 0.03 0.08)
``time_offset`` float     added to ray.time; editing it through ``mi.traverse`` animates the
                          sky without recompiling (0)
=============== ========= ===================================================
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from mitsdf.platform.kernel_data import inverse, opaque_values
from mitsdf.platform.props import (ConstantColor, ParameterError, check_invertible,
                                   check_value, d65, fail, read_float, read_rgb,
                                   read_transform, reject_unknown, rgb_to_emission)

# Infinite emitters have no scene bounds here (Python emitters get no set_scene call): the
# sampled position sits this far along the direction, far outside any scene of ours.
FAR = 1e5


class ProceduralSky(mi.Emitter):
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__

    PLUGIN = ""
    COLORS = {}        # name -> default rgb
    FLOATS = {}        # name -> (default, must be positive)

    def __init__(self, props):
        super().__init__(props)
        plugin = self.PLUGIN
        self.m_flags = mi.EmitterFlags.Infinite | mi.EmitterFlags.SpatiallyVarying
        self.to_world = read_transform(props, plugin)
        check_invertible(plugin, "to_world", np.array(self.to_world.matrix).reshape(4, 4))
        floats = dict(scale=(1.0, True), speed=(1.0, False), time_offset=(0.0, False),
                      **self.FLOATS)
        self.positive = {k: p for k, (_, p) in floats.items()}
        self.floats = {k: mi.Float(read_float(props, plugin, k, v, positive=p))
                       for k, (v, p) in floats.items()}
        colors = dict(base_color=[0.02, 0.03, 0.08], **self.COLORS)
        self.colors = {k: read_rgb(props, plugin, k, v) for k, v in colors.items()}
        reject_unknown(props, plugin, ["to_world"] + list(floats) + list(colors))
        self._refresh()

    def _refresh(self):
        """The accepted values, and the kernel's own copies of the parameters, made in one fixed order (see
        mitsdf.platform.kernel_data), so an edit through mi.traverse changes values, not the kernel."""
        self._accepted = self._values()
        m = self._accepted[2]
        values = opaque_values([(k, mi.Float, float(v[0])) for k, v in self.floats.items()]
                               + [("to_local", mi.Transform4f,
                                   inverse(m).astype(np.float32))])
        self.local_frame = values.pop("to_local")
        self.scalars = values
        # The colours upsampled as emissions (see mitsdf.platform.props.ConstantColor).
        self.spectra = {k: ConstantColor([float(c[0]) for c in v], emissive=True)
                        for k, v in self.colors.items()}

    def radiance(self, d_local, time, colors, to_spectrum):
        """The sky's radiance toward ``d_local``: ``colors`` holds its colour parameters already
        in the variant's spectrum, ``to_spectrum`` turns a colour computed in RGB into it."""
        raise NotImplementedError

    def _eval_world(self, d, time, wavelengths, whitepoint=True):
        local = dr.normalize(self.local_frame @ d)
        colors = {k: c.eval(wavelengths, whitepoint) for k, c in self.spectra.items()}
        return self.radiance(local, time + self.scalars["time_offset"], colors,
                             lambda rgb: rgb_to_emission(rgb, wavelengths, whitepoint))

    def eval(self, si, active=True):
        return dr.select(active, self._eval_world(-si.wi, si.time, si.wavelengths), 0.0)

    def sample_direction(self, it, sample, active=True):
        d = mi.warp.square_to_uniform_sphere(sample)
        ds = dr.zeros(mi.DirectionSample3f)
        ds.p = dr.fma(d, FAR, it.p)
        ds.n = -d
        ds.d = d
        ds.dist = mi.Float(FAR)
        ds.pdf = mi.Float(dr.inv_four_pi)
        ds.time = it.time
        ds.delta = mi.Bool(False)
        ds.emitter = mi.EmitterPtr(self)
        weight = self._eval_world(d, it.time, it.wavelengths) * (4.0 * dr.pi)
        return ds, dr.select(active, weight, 0.0)

    def pdf_direction(self, it, ds, active=True):
        return dr.select(active, mi.Float(dr.inv_four_pi), 0.0)

    def eval_direction(self, it, ds, active=True):
        return dr.select(active, self._eval_world(ds.d, it.time, it.wavelengths), 0.0)

    def sample_wavelengths(self, si, sample, active=True):
        """As Mitsuba's ``envmap``: in spectral variants wavelengths importance-sampled from the
        D65 illuminant (stratified by ``sample_shifted``), weighted by the radiance toward
        ``-si.wi`` over their density; elsewhere no wavelengths and the radiance itself."""
        if mi.is_spectral:
            wavelengths, weight = d65().sample_spectrum(si, mi.sample_shifted(sample), active)
            # The D65 factor is in the sampling weight: the radiance without it (dividing it
            # out would give 0 / 0 at a wavelength sampled just past the CIE range).
            radiance = self._eval_world(-si.wi, si.time, wavelengths, whitepoint=False)
            return wavelengths, dr.select(active, weight * radiance, 0.0)
        return mi.Color0f(), dr.select(active, self._eval_world(-si.wi, si.time, None), 0.0)

    def traverse(self, cb):
        for k, v in {**self.floats, **self.colors}.items():
            cb.put(k, v, mi.ParamFlags.NonDifferentiable)
        cb.put("to_world", self.to_world, mi.ParamFlags.NonDifferentiable)

    def _values(self):
        """The parameters as Python values (what an edit is checked on, and undone to)."""
        return ({k: float(v[0]) for k, v in self.floats.items()},
                {k: [float(c[0]) for c in v] for k, v in self.colors.items()},
                np.array(self.to_world.matrix, dtype=np.float64).reshape(4, 4))

    def parameters_changed(self, keys=[]):
        # Checked as a load checks them (read_float, read_rgb, read_transform); a refused
        # edit is undone, so the sky keeps rendering what it rendered before.
        floats, colors, m = self._values()
        try:
            for k, v in floats.items():
                check_value(self.PLUGIN, k, v, self.positive[k])
            for k, rgb in colors.items():
                check_value(self.PLUGIN, k, rgb)
                if min(rgb) < 0:
                    fail(self.PLUGIN, k, f"must be non-negative (got {rgb})")
            check_value(self.PLUGIN, "to_world", m.ravel().tolist())
            check_invertible(self.PLUGIN, "to_world", m)
        except ParameterError:
            floats, colors, m = self._accepted
            for k, v in floats.items():
                mi.set_property(self.floats[k], mi.Float(v))
            for k, rgb in colors.items():
                mi.set_property(self.colors[k], mi.Color3f(rgb))
            mi.set_property(self.to_world, mi.Transform4f(m.astype(np.float32)))
            raise
        self._refresh()

    def to_string(self):
        vals = ", ".join(f"{k}={float(v[0])}" for k, v in self.floats.items())
        return f"{type(self).__name__}[{vals}]"
