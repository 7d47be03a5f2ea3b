"""The command line (:mod:`.cli`: ``freefloat ...``) and the benchmark (:mod:`.bench`)."""
