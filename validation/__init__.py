"""freefloat validation harness: MuJoCo in the loop, analytic comparison, outputs, CLI."""
