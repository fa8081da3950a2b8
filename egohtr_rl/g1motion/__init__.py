"""G1 motion files: their layouts, detection, reading, writing, conversion and the conversion cache.

Modules, top to bottom (each imports only those below it, and ``motion``, ``robot``, ``scene``):

- ``reference``: a task's reference motion from any layout, read once, converted and cached on first use;
- ``convert``: any layout -> ``RobotMotion`` at the training rate (resampled, bodies by FK);
- ``detect``: which layout a file holds, from one read of its bytes (``G1File``);
- ``robot_io`` (this project's npz, LAFAN1-G1 CSV), ``peer_formats`` (holosoma npz, GMR pickle),
  ``foot_contacts`` (contact labels from the feet, for files without them).

Human motion and the shared types (``RobotMotion``) live in ``egohtr_rl.motion``, below ``robot`` and ``scene``.
"""
