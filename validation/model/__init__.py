"""Stage 1, model intake: one MJCF (or URDF) file into MuJoCo and Pinocchio, proven to be the
same robot, with what the analytic model does not cover refused by name.

- :mod:`.loader`: the loading (both engines, the mapping between them);
  :mod:`.refusals`: every refusal, one table;
- :mod:`.identity`: per-body mass properties and per-joint axes compared across the engines;
- :mod:`.actuation`: the servo and motor sets and which one a run drives;
  :mod:`.servo`: the velocity servos' modes;
- :mod:`.flexible`: elastic joints (the rigid model, the linearised plant's modes);
- :mod:`.mj_adapter`: MuJoCo's own physical read-outs (the independent reference);
- :mod:`.urdf`: ``freefloat import-urdf``.
"""
