"""Run the user controller of stacked_reactionless.py on two shipped scenarios: both hands of
dual_arm on their lines (stacked J*), and the 7-joint arm's reactionless line (the reaction
null space). Prints every check and the base attitude change."""

from __future__ import annotations

from stacked_reactionless import StackedReactionless

import freefloat


def show(res: freefloat.Result) -> None:
    print(f"{res.summary['scenario']}: {res.status}, passed = {res.passed}")
    for name, c in res.checks.items():
        print(f"  {'PASS' if c.passed else 'FAIL'}  {name:30s} {c.value:10.3e} {c.unit}")


class TwoHands(StackedReactionless):
    """The scenario's gain (dual-arm-lines: K = 10 1/s; seed7's servos allow only 4)."""

    def __init__(self, robot: freefloat.RobotDescription) -> None:
        super().__init__(robot, gain=10.0)


dual = freefloat.run(freefloat.load("dual-arm-lines"), controller=TwoHands)
show(dual)
rl = freefloat.run(freefloat.load("seed7-line-reactionless"), controller=StackedReactionless)
show(rl)
print(f"base attitude change with the user's reactionless controller: "
      f"{rl.checks['base_attitude_change'].value:.3e} rad")
raise SystemExit(0 if dual.passed and rl.passed else 1)
