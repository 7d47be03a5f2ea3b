"""Rerun side of a run, one job per module.

- :mod:`.viewer`: the viewer process (discovery, reachability, ``freefloat view``, ending it);
- :mod:`.layout`: time-series panels and the default blueprint (units from ``columns``);
- :mod:`.recorder`: :class:`~.recorder.RunRecorder`, the batching, columnar recorder;
- :mod:`.geometry`: MjModel geoms as Rerun shapes, labels on bodies, scene bounding box;
- :mod:`.scene`: the static 3D scene (bodies, planned line, markers, trails) and its labels;
- :mod:`.readback`: reading an .rrd back (the run's read-back check, tests, reports);
- :mod:`.child`: a file recording written by a forked child (``freefloat run``'s cold start).
"""
