"""Intervals of a run where something held: the controller near a singularity, torques clipped,
servo commands clamped. One routine finds the runs of a boolean series; each report says what
it reads."""

from __future__ import annotations

import numpy as np


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of consecutive True in ``mask``, in order."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return []
    edges = np.diff(np.r_[0, m.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def singular(diagnostics, threshold: float, cols: dict, ctrl_dt: float) -> list[dict]:
    """Ticks whose ``sigma_min`` diagnostic is below the DLS ``threshold``, with the smallest
    sigma, the largest damping and the worst tracking error recorded inside each
    (``diagnostics``: a :class:`~freefloat.validation.run.buffers.TickDiagnostics`)."""
    arr = np.column_stack([diagnostics.times(), diagnostics.column("sigma_min"),
                           diagnostics.column("damping_sq", 0.0)])
    out = []
    for i, j in true_runs(arr[:, 1] < threshold):
        t0, t1 = float(arr[i, 0]), float(arr[j, 0])
        worst = None
        if "tracking_error" in cols:
            sel = (cols["t"] >= t0) & (cols["t"] <= t1 + ctrl_dt)
            worst = float(cols["tracking_error"][sel].max()) if sel.any() else None
        out.append({"t_start": t0, "t_end": t1, "sigma_min": float(arr[i:j + 1, 1].min()),
                    "max_damping": float(np.sqrt(arr[i:j + 1, 2].max())),
                    "worst_tracking_error": worst})
    return out


def torque_saturated(diagnostics) -> list[dict]:
    """Ticks where the controller clipped a joint torque to the motor limit (its ``saturated``
    diagnostic), with the peak unclipped torque inside each (``diagnostics``: a
    :class:`~freefloat.validation.run.buffers.TickDiagnostics`)."""
    arr = np.column_stack([diagnostics.times(), diagnostics.column("saturated"),
                           diagnostics.column("tau_peak")])
    return [{"t_start": float(arr[i, 0]), "t_end": float(arr[j, 0]), "ticks": j - i + 1,
             "peak_unclipped_torque": float(np.max(arr[i:j + 1, 2]))}
            for i, j in true_runs(arr[:, 1] > 0)]


def servo_clamped(t: np.ndarray, commanded: np.ndarray, applied: np.ndarray, names) -> list[dict]:
    """Per joint, the physics steps where MuJoCo applied another rate than commanded (the
    command clamped to ``ctrlrange``): ``{joint, t_start, t_end, limit, worst_command}``."""
    out = []
    for j, nm in enumerate(names):
        cmd = np.asarray(commanded[:, j], dtype=float)
        for k, e in true_runs(cmd != applied[:, j]):
            worst = int(k + np.argmax(np.abs(cmd[k:e + 1] - applied[k:e + 1, j])))
            out.append({"joint": nm, "t_start": float(t[k]),
                        "t_end": float(t[min(e + 1, len(t) - 1)]),
                        "limit": float(applied[worst, j]), "worst_command": float(cmd[worst])})
    return sorted(out, key=lambda x: x["t_start"])
