"""ghost_sky: the seed's second background, a ghost over sine-wave clouds.

Parameters of every procedural sky (``to_world``, ``scale``, ``speed``, ``base_color``,
``time_offset``; see ``sky_emitter``), plus:

================= === ================================
``ghost_color``   rgb the ghost's body (0.9 0.9 0.95)
``eye_color``     rgb its eyes (0.02 0.02 0.05)
``cloud_color``   rgb the clouds (0.35 0.35 0.45)
================= === ================================

.. code-block:: xml

    <emitter type="ghost_sky">
        <rgb name="cloud_color" value="0.4, 0.3, 0.5"/>
    </emitter>
"""

import mitsuba as mi

from mitsdf.emitters import sky
from mitsdf.plugins.sky_emitter import ProceduralSky


class GhostSky(ProceduralSky):
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__

    PLUGIN = "ghost_sky"
    COLORS = {"ghost_color": [0.9, 0.9, 0.95], "eye_color": [0.02, 0.02, 0.05],
              "cloud_color": [0.35, 0.35, 0.45]}

    def radiance(self, d, time, c, to_spectrum):
        f = self.scalars
        return sky.ghost_sky(d, time, f["scale"], f["speed"], c["ghost_color"], c["eye_color"],
                             c["cloud_color"], c["base_color"])


mi.register_emitter("ghost_sky", GhostSky)
