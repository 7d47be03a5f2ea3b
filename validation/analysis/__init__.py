"""Stage 3, analysis: from the raw physics buffers to recorded samples and analytic references.

- :mod:`.samples`: the recorded samples (MuJoCo's read-outs, the predictions, the checks' inputs);
- :mod:`.prediction`: the analytic base drift (CoM constraint, momentum model);
- :mod:`.closed_forms`: independent planar references;
- :mod:`.intervals`: intervals where something held (singularity, saturation).

The checks that judge these samples are :mod:`freefloat.validation.checks` (stage 4).
"""

import importlib

_SUBMODULES = ("samples", "prediction", "closed_forms", "intervals")


def __getattr__(name: str):
    """``freefloat.validation.analysis`` was the module that is now :mod:`.samples`: its names
    are still reachable here (``from freefloat.validation.analysis import Analysis``)."""
    if name.startswith("_") or name in _SUBMODULES:
        raise AttributeError(f"module 'freefloat.validation.analysis' has no attribute {name!r}")
    samples = importlib.import_module("freefloat.validation.analysis.samples")

    try:
        return getattr(samples, name)
    except AttributeError:
        raise AttributeError(f"module 'freefloat.validation.analysis' has no attribute "
                             f"{name!r} (nor has its former content, now "
                             f"freefloat.validation.analysis.samples)") from None
