"""firework: the seed's first background, a colour-changing flower of cosines.

Parameters of every procedural sky (``to_world``, ``scale``, ``speed``, ``base_color``,
``time_offset``; see ``sky_emitter``), plus:

============== ===== ==================================================
``petals``     float number of petals, > 0 (6)
``intensity``  float brightness of the flower, >= 0 (1)
============== ===== ==================================================

.. code-block:: xml

    <emitter type="firework">
        <float name="petals" value="8"/>
        <float name="speed" value="0.5"/>
    </emitter>
"""

import mitsuba as mi

from mitsdf.emitters import sky
from mitsdf.plugins.sky_emitter import ProceduralSky


class Firework(ProceduralSky):
    # The module docstring is the plugin's reference; help() on the class shows it too.
    __doc__ = __doc__

    PLUGIN = "firework"
    FLOATS = {"petals": (6.0, True), "intensity": (1.0, False)}

    def radiance(self, d, time, colors, to_spectrum):
        f = self.scalars
        return sky.firework(d, time, f["scale"], f["speed"], f["petals"], f["intensity"],
                            colors["base_color"], to_spectrum)


mi.register_emitter("firework", Firework)
