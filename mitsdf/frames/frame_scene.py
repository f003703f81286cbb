"""A loaded scene that follows the frames: each frame's defines are edited in place where they
map to a traversable parameter, and the scene is reloaded where they do not.

Where a define lands is read from the XML (its includes followed): a ``$name`` that is the
whole value of a ``<float>``, ``<integer>``, ``<rgb>``, ``<point>`` or ``<vector>`` of an
object Mitsuba can name (an ``id``, the integrator, a sensor, and the nested objects below
them) is looked up in ``mi.traverse``, and edited there if the loaded value is the define's.
Anything else (a part of a transform, a film size, a string) is a reload. A reload frees the
previous scene first: Mitsuba's instance ids, which its kernels hold, depend on every object
alive, so only then is the new scene's kernel the one already compiled.
"""

import gc
import os
import xml.etree.ElementTree as ET

import numpy as np

# XML tags that make an object (a plugin instance); everything else is a property.
OBJECT_TAGS = {"shape", "bsdf", "emitter", "sensor", "film", "sampler", "rfilter",
               "integrator", "texture", "medium", "phase", "volume", "spectrum_texture"}
VALUE_TAGS = {"float", "integer", "rgb", "point", "vector"}


class Use:
    """Where the XML reads ``$name``: ``tag`` of the property, ``prop`` its name, ``whole``
    whether ``$name`` is the whole value, ``chain`` the objects above it (tag, id, name)."""

    def __init__(self, tag, prop, whole, chain):
        self.tag, self.prop, self.whole, self.chain = tag, prop, whole, chain


def define_uses(path, names):
    """name -> [Use] for each of ``names`` the scene file (and its includes) reads."""
    uses = {n: [] for n in names}
    sensors = [0]

    def walk(elem, chain, folder):
        for child in elem:
            if child.tag == "include":
                inc = os.path.join(folder, child.get("filename", ""))
                if os.path.isfile(inc):
                    walk(ET.parse(inc).getroot(), chain, os.path.dirname(inc))
                continue
            if child.tag == "default":
                continue
            for attr, text in child.attrib.items():
                for n in names:
                    if f"${n}" in text:
                        uses[n].append(Use(child.tag, child.get("name"), text == f"${n}"
                                           and attr == "value", chain))
            if child.tag in OBJECT_TAGS:
                index = None
                if child.tag == "sensor" and not chain:
                    index, sensors[0] = sensors[0], sensors[0] + 1
                walk(child, chain + [(child.tag, child.get("id"), child.get("name"), index)],
                     folder)
            else:
                walk(child, chain, folder)

    try:
        walk(ET.parse(path).getroot(), [], os.path.dirname(os.path.abspath(path)))
    except ET.ParseError:
        pass        # malformed: the load reports it, with its file and line, before any frame
    return uses


def integer_names(uses):
    """The defines read by an ``<integer>``: whole-number results stay integers there."""
    return {n for n, us in uses.items() if any(u.tag == "integer" for u in us)}


def _candidate_keys(use):
    """The (owner, mi.traverse key) pairs ``use`` may be, most likely first; [] if Mitsuba
    cannot name it. The owner is "scene" for an object with an id, "integrator" or "sensor N"
    for those without one (whose scene-level key is their address), traversed on their own."""
    if not use.whole or use.tag not in VALUE_TAGS or not use.chain or not use.prop:
        return []
    tag, oid, _, index = use.chain[0]
    if oid:
        owner, parts = "scene", [oid]
    elif tag == "integrator":
        owner, parts = "integrator", []
    elif tag == "sensor" and index is not None:
        owner, parts = f"sensor {index}", []
    else:
        return []    # an unnamed shape or emitter: Mitsuba's key is its address
    key = ".".join(parts + [name or ctag for ctag, _, name, _ in use.chain[1:]] + [use.prop])
    return [(owner, key), (owner, key + ".value")]


def _traverse(scene, owner):
    import mitsuba as mi
    if owner == "scene":
        return mi.traverse(scene)
    if owner == "integrator":
        return mi.traverse(scene.integrator())
    index = int(owner.split()[1])
    return mi.traverse(scene.sensors()[index]) if index < len(scene.sensors()) else {}


def _matches(current, text):
    """Whether the loaded parameter ``current`` holds the XML text ``text``."""
    try:
        want = np.array([float(v) for v in text.split(",")])
        have = np.array(current, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        return False
    if want.size == 1 and have.size > 1:
        want = np.full(have.size, want[0])
    return want.size == have.size and np.allclose(have, want, rtol=1e-5, atol=1e-7)


def _typed(current, text):
    """``text`` as a value of ``current``'s type, for ``params[key] = ...``."""
    values = [float(v) for v in text.split(",")]
    if isinstance(current, bool):
        raise TypeError("boolean")
    if isinstance(current, int):
        return int(values[0])
    if isinstance(current, float):
        return values[0]
    if len(values) == 1:
        return type(current)(values[0])
    return type(current)(*values)


class FrameScene:
    """A scene file loaded for one frame after another.

    path: the XML file; varying: the names of the defines whose value changes between frames;
    uses: :func:`define_uses` of them; prepare: called with every scene loaded (tracer
    presets, refusals), or None; loader: ``(path, defines) -> scene`` (default
    :func:`mitsdf.frames.scene_file.load_scene`).
    """

    def __init__(self, path, varying, uses, prepare=None, loader=None):
        if loader is None:
            from mitsdf.frames.scene_file import load_scene as loader
        self.path, self.varying, self.uses = path, set(varying), uses
        self.prepare, self.loader = prepare, loader
        self.scene, self.params, self.loaded, self.keys = None, {}, None, {}
        self.reloads = 0

    def _load(self, defines):
        if self.scene is not None:
            self.scene, self.params = None, {}
            gc.collect()       # the old scene's instance ids free for the new one's
            self.reloads += 1
        self.scene = self.loader(self.path, defines)
        if self.prepare is not None:
            self.prepare(self.scene)
        self.loaded = dict(defines)
        if self.reloads == 0:
            self.keys = self._resolve(defines)

    def _resolve(self, defines):
        """name -> [(owner, key)] for the varying defines every use of which is a
        traversable value holding the loaded text; the others reload."""
        keys = {}
        for name in self.varying:
            found = []
            for use in self.uses.get(name, []):
                pair = next(((o, k) for o, k in _candidate_keys(use)
                             if k in self._params(o) and _matches(self._params(o)[k],
                                                                  defines[name])), None)
                if pair is None:
                    found = None
                    break
                found.append(pair)
            if found:
                keys[name] = found
        return keys

    def _params(self, owner):
        if owner not in self.params:
            self.params[owner] = _traverse(self.scene, owner)
        return self.params[owner]

    @property
    def edited(self):
        """The varying defines edited in place (the others reload the scene)."""
        return sorted(self.keys)

    def show(self, frame):
        """Make the scene frame ``frame``'s (a :class:`mitsdf.frames.plan.Frame`); returns it."""
        from mitsdf.frames.render import set_time
        loaded = self.scene is None or any(self.loaded.get(n) != v for n, v in
                                           frame.defines.items() if n not in self.keys)
        if loaded:
            self._load(frame.defines)
        # After a load the edited values are set too, though the load gave them: every frame
        # then does the same work before its render, and renders the same kernel.
        changed = {n: v for n, v in frame.defines.items()
                   if n in self.keys and (loaded or self.loaded.get(n) != v)}
        if changed:
            owners = set()
            for name, text in changed.items():
                for owner, key in self.keys[name]:
                    params = self._params(owner)
                    params[key] = _typed(params[key], text)
                    owners.add(owner)
            for owner in sorted(owners):
                self.params[owner].update()
            self.loaded.update(changed)
        if frame.time is not None:
            set_time(self.scene.sensors()[0], frame.time)
        # Whatever a load or an edit left pending (a sensor's camera transform) is evaluated
        # now, in its own kernel: fused into the render it would make frame 0's kernel, after
        # a load with nothing edited, another than the next frames'.
        import drjit as dr
        dr.eval()
        return self.scene
