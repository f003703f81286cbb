"""The command line (``cli``: ``mitsdf render``, ``mesh``, ``bench``, ...). The top room: it
may import every room below, and the studies (``mitsdf bench``)."""
