"""phong: the seed's Phong look as an energy-conserving BSDF (modified Phong, Lafortune and
Willems 1994), usable by ``sdf_phong`` and by Mitsuba's own integrators.

========================= ============== ===================================================
``diffuse_reflectance``   rgb or texture albedo k_d (0.5)
``specular_reflectance``  rgb            specular albedo k_s (0.2)
``exponent``              float          Phong exponent n, > 0 (30)
========================= ============== ===================================================

f(wi, wo) = k_d / pi + k_s (n + 2) / (2 pi) max(0, cos a)^n, a the angle between wo and the
mirror direction of wi. Energy conservation needs k_d + k_s <= 1 per channel: a scene that
asks for more is refused, not clamped. Sampling picks the diffuse or the specular lobe in
proportion to their mean albedos; ``pdf`` is the mixture density, so sample, eval and pdf agree.
The reflectances are upsampled as Mitsuba's ``srgb`` texture does (spectral: the sRGB model at
the ray's wavelengths; mono: the luminance); k_d + k_s <= 1 is checked on the rgb values given.

.. code-block:: xml

    <bsdf type="phong">
        <rgb name="diffuse_reflectance" value="0.7, 0.2, 0.2"/>
        <rgb name="specular_reflectance" value="0.25"/>
        <float name="exponent" value="40"/>
    </bsdf>
"""

import math

import drjit as dr
import mitsuba as mi

from mitsdf.platform.props import ConstantColor, ParameterError, fail, read_float, reject_unknown

PLUGIN = "phong"


def _constant_rgb(props, name, default):
    """The property as a constant colour (a list), or None when it is a texture."""
    value = props.get(name, default)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return [float(value)] * 3
    try:
        return [float(value[i]) for i in range(3)]
    except Exception:
        return None


class PhongBSDF(mi.BSDF):
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__

    def __init__(self, props):
        super().__init__(props)
        kd = _constant_rgb(props, "diffuse_reflectance", 0.5)
        if kd is not None:  # before get_texture, whose own refusal would not name phong
            self._check_albedo("diffuse_reflectance", kd)
        self.kd = props.get_texture("diffuse_reflectance", 0.5)
        ks = _constant_rgb(props, "specular_reflectance", 0.2)
        if ks is None:
            fail(PLUGIN, "specular_reflectance", "must be a constant colour")
        self._check_albedo("specular_reflectance", ks)
        self.exponent = read_float(props, PLUGIN, "exponent", 30.0, positive=True)
        self.ks = mi.Color3f(ks)
        if kd is not None and not mi.is_rgb:  # _validate cannot read the RGB back here
            self._check_sum("specular_reflectance", kd, ks)
        self._derive(*self._validate("specular_reflectance"))
        reject_unknown(props, PLUGIN, ["diffuse_reflectance", "specular_reflectance", "exponent"])
        self.m_components = [mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide,
                             mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide]
        self.m_flags = self.m_components[0] | self.m_components[1]

    @staticmethod
    def _check_albedo(name, rgb):
        if not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in rgb):
            fail(PLUGIN, name, f"must have components in [0, 1] (got {rgb})")

    def _validate(self, named):
        """The checks of load on the current k_d and k_s, naming ``named`` (the edited one)
        when their sum exceeds 1. Returns (k_d mean, k_s mean)."""
        ks = [round(float(self.ks[i][0]), 6) for i in range(3)]  # float32 read, legible
        self._check_albedo("specular_reflectance", ks)
        if self.kd.is_spatially_varying() or not mi.is_rgb:
            # Outside RGB variants a constant k_d is stored upsampled (its luminance, or the
            # coefficients of Mitsuba's sRGB model), not as RGB: bound it as a texture. Its RGB
            # value was checked against k_s at load, in __init__.
            kd, kd_max, kd_mean = None, float(self.kd.max()), float(dr.ravel(self.kd.mean())[0])
        else:
            value = self.kd.eval(dr.zeros(mi.SurfaceInteraction3f))
            kd = [round(float(value[i][0]), 6) for i in range(3)]
            self._check_albedo("diffuse_reflectance", kd)
            kd_max, kd_mean = max(kd), sum(kd) / 3
        self._check_sum(named, kd if kd is not None else kd_max, ks)
        return kd_mean, self._ks_mean(ks)

    @staticmethod
    def _ks_mean(ks):
        """k_s's mean in the variant's spectrum, as k_d's ``mean()`` is."""
        return ConstantColor(ks, emissive=False).mean()

    @staticmethod
    def _check_sum(named, kd, ks):
        """k_d + k_s <= 1 per channel; ``kd`` a colour, or a float bound of a texture."""
        worst = [a + b for a, b in zip(kd, ks)] if isinstance(kd, list) else [kd + max(ks)]
        if max(worst) > 1.0 + 1e-6:
            other = ({"specular_reflectance", "diffuse_reflectance"} - {named}).pop()
            fail(PLUGIN, named, f"plus {other} exceeds 1 (k_d={kd}, k_s={ks}): "
                 "the BSDF would create energy")

    def _derive(self, kd_mean, ks_mean):
        """The lobe choice probability, and a snapshot of the accepted values to restore after
        a refused edit. Opaque, so an edit changes values, not the kernel."""
        self.p_diffuse = dr.opaque(mi.Float, kd_mean / max(kd_mean + ks_mean, 1e-12))
        dr.make_opaque(self.ks)
        # k_s in the variant's spectrum, upsampled as Mitsuba's srgb texture (a reflectance).
        self._ks = ConstantColor([float(self.ks[i][0]) for i in range(3)], emissive=False)
        tex = mi.traverse(self.kd)
        self._accepted = (mi.Color3f(self.ks), {k: type(tex[k])(tex[k]) for k in tex.keys()})

    def _restore(self):
        ks, kd = self._accepted
        mi.set_property(self.ks, ks)  # in place: the caller's mi.traverse reads this object
        tex = mi.traverse(self.kd)
        for k, v in kd.items():
            tex[k] = v
        tex.update()

    # ---- lobes -----------------------------------------------------------------------------
    def _kd(self, si, active):
        return self.kd.eval(si, active)

    def _lobe_cos(self, wi, wo):
        mirror = mi.Vector3f(-wi.x, -wi.y, wi.z)
        return dr.maximum(dr.dot(mirror, wo), 0.0)

    def _eval_pdf(self, si, wo, active):
        wi = si.wi
        cos_i, cos_o = mi.Frame3f.cos_theta(wi), mi.Frame3f.cos_theta(wo)
        ok = active & (cos_i > 0) & (cos_o > 0)
        c = self._lobe_cos(wi, wo)
        lobe = dr.power(c, self.exponent)
        n = self.exponent
        # In RGB variants k_s itself (gradients reach the traversed parameter); elsewhere its
        # upsampled copy, which Mitsuba's sRGB model fetch cannot differentiate.
        ks = self.ks if mi.is_rgb else self._ks.eval(si.wavelengths)
        f = self._kd(si, ok) * dr.inv_pi + ks * ((n + 2) * 0.5 * dr.inv_pi) * lobe
        pdf = (self.p_diffuse * cos_o * dr.inv_pi
               + (1 - self.p_diffuse) * (n + 1) * 0.5 * dr.inv_pi * lobe)
        return dr.select(ok, f * cos_o, 0.0), dr.select(ok, pdf, 0.0)

    # ---- the BSDF interface ------------------------------------------------------------------
    def sample(self, ctx, si, sample1, sample2, active=True):
        wi = si.wi
        active = mi.Bool(active) & (mi.Frame3f.cos_theta(wi) > 0)
        diffuse = sample1 < self.p_diffuse
        wo_d = mi.warp.square_to_cosine_hemisphere(sample2)
        # Specular: cos^n lobe around the mirror direction.
        cos_a = dr.power(1.0 - sample2.x, 1.0 / (self.exponent + 1.0))
        sin_a = dr.safe_sqrt(1.0 - cos_a * cos_a)
        phi = dr.two_pi * sample2.y
        local = mi.Vector3f(sin_a * dr.cos(phi), sin_a * dr.sin(phi), cos_a)
        mirror = mi.Vector3f(-wi.x, -wi.y, wi.z)
        wo_s = mi.Frame3f(mirror).to_world(local)
        wo = dr.select(diffuse, wo_d, wo_s)

        value, pdf = self._eval_pdf(si, wo, active)
        bs = dr.zeros(mi.BSDFSample3f)
        bs.wo = wo
        bs.pdf = pdf
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(dr.select(diffuse, int(mi.BSDFFlags.DiffuseReflection),
                                              int(mi.BSDFFlags.GlossyReflection)))
        bs.sampled_component = dr.select(diffuse, mi.UInt32(0), mi.UInt32(1))
        ok = active & (pdf > 0)
        return bs, dr.select(ok, value / dr.select(ok, pdf, 1.0), 0.0)

    def eval(self, ctx, si, wo, active=True):
        return self._eval_pdf(si, wo, active)[0]

    def pdf(self, ctx, si, wo, active=True):
        return self._eval_pdf(si, wo, active)[1]

    def eval_pdf(self, ctx, si, wo, active=True):
        return self._eval_pdf(si, wo, active)

    def eval_diffuse_reflectance(self, si, active=True):
        return self._kd(si, active)

    def traverse(self, cb):
        cb.put("diffuse_reflectance", self.kd, mi.ParamFlags.Differentiable)
        cb.put("specular_reflectance", self.ks, mi.ParamFlags.Differentiable if mi.is_rgb
               else mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=[]):
        named = "diffuse_reflectance" if keys == ["diffuse_reflectance"] else "specular_reflectance"
        try:
            means = self._validate(named)
        except ParameterError:
            self._restore()  # a refused edit leaves the previous, valid BSDF
            raise
        self._derive(*means)

    def to_string(self):
        return (f"PhongBSDF[diffuse_reflectance={self.kd}, specular_reflectance={self.ks}, "
                f"exponent={self.exponent}]")


mi.register_bsdf(PLUGIN, PhongBSDF)
