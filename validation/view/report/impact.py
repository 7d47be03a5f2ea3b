"""The run report's impact section: the impulse and every degree of freedom's velocity jump
against their predictions (summary.json ``impact``, validation/analysis/impact.py)."""

from __future__ import annotations

import numpy as np

from freefloat.validation.view.plotting import new_figure


def impact_section(page, summary: dict) -> None:
    """A table of the impulse figures and a bar chart of dqvel measured vs M^-1 J_c^T P."""
    imp = summary.get("impact")
    if not imp:
        return
    page.h2("Impact")
    P = np.array(imp["impulse"])
    F = np.array(imp["impulse_contact_force_sum"])
    rows = [["contact time", f"{imp['contact_time']:.4g}", "s",
             f"from t = {imp['t_before']:.4g} s (last contact-free step)"],
            ["impulse |P| (target's momentum change, exact)", f"{np.linalg.norm(P):.6g}", "N s",
             "the target feels no other force"],
            ["sum of mj_contactForce dt", f"{np.linalg.norm(F):.6g}", "N s",
             f"{np.linalg.norm(F - P) / np.linalg.norm(P):.2%} off P (exact only for one-stage "
             "integrators: RK4's stages each see their own force)"]]
    if "normal_impulse" in imp:
        pn = imp["normal_impulse"]
        for k in ("free", "locked"):
            mdl = imp[f"normal_impulse_model_joints_{k}"]
            rows.append([f"normal impulse model, joints {k}", f"{mdl:.6g}", "N s",
                         f"measured {pn:.6g} ({pn / mdl - 1:+.2%}); e = "
                         f"{imp['restitution']:.3f}"])
    page.table(["quantity", "value", "unit", "note"], rows)
    names = imp["dof"]
    dq, pred = np.array(imp["dqvel"]), np.array(imp["dqvel_predicted"])
    fig = new_figure()
    ax = fig.add_subplot()
    x = np.arange(len(names))
    ax.bar(x - 0.2, dq, 0.4, label="MuJoCo dqvel")
    ax.bar(x + 0.2, pred, 0.4, label="M^-1 J_c^T P")
    ax.set_xticks(x, names, rotation=70, fontsize=7)
    ax.set_ylabel("velocity jump [m/s or rad/s]")
    ax.set_title("Velocity jump of every degree of freedom at the impact")
    ax.legend()
    page.figure(fig, "impact_velocity_jumps", "Every degree of freedom's velocity jump over "
                "the impact, MuJoCo against M^-1 J_c^T P (the exact impulse P, the mass matrix "
                "and contact Jacobian before the impact)")
