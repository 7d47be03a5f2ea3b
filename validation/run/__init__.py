"""Stage 2, the run: from a scenario to a finished simulation.

- :mod:`.prepare`: everything a run needs before its first step (model, timing, initial state,
  references, the controller built), :mod:`.prepared`: what it returns (:class:`RunSetup`),
  :mod:`.references`: the hand lines and joint paths checked against the model;
  :mod:`.budget`: rates and memory, known beforehand;
- :mod:`.controllers`: a built-in or the user's controller from ``[controller]``;
  :mod:`.model_provenance`: which models the built controller really holds (read back);
- :mod:`.simulate`: the closed loop in Python (the reference), :mod:`.compiled_loop`: the same
  loop through the compiled kernel;
  :mod:`.buffers`: the run's buffers, :mod:`.tick`: one control tick and its checks;
- :mod:`.runner`: one scenario end to end (prepare, simulate, analyse, check, write).
"""
