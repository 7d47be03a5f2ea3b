"""The command line and the benchmark: :mod:`.cli` (``freefloat ...``: the parser and each
subcommand), :mod:`.check` (``freefloat check``: scenarios on worker processes), :mod:`.tables`
(what the terminal shows of a run), :mod:`.args` (exit codes, the scenario a command line
names), :mod:`.bench` (``freefloat bench``)."""
