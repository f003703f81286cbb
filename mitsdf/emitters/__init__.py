"""The procedural skies the emitter plugins evaluate (``sky``). Imports: ``mitsdf.platform``."""
