"""bimode-edu: the Bi-MoDe experiment rebuilt in simulation, for teaching.

One package per concern, each importing only from those below it (``tests/test_layout.py``
checks it):

* ``runtime``: the cache (``cache``), safe writes and provenance (``files``), stops
  (``interrupts``), run-time switches (``settings``), the worker pool (``pool``), and arithmetic
  that rounds the same on every CPU (``repeatable``);
* ``control``: the robot (``robot``, ``kinematics``, ``gravity``), the observers and four-channel
  bilateral control (``observers``, ``bilateral``), the one simulation loop (``sim``), and a
  simple operator with the two teleoperation experiments (``hand``, ``teleop``);
* ``task``: directives and levels (``directives``), the board and its ink (``whiteboard``), the
  scripted operator (``demonstrator``), trials at 1 kHz (``episode``) and their features
  (``metrics``);
* ``data``: one HDF5 file per demonstration (``storage``), the collection (``collect``), training
  samples (``dataset``, ``resample``, ``augment``) and LeRobotDataset v3.0 (``lerobot``);
* ``learning``: the CVAE Transformer with adaLN-Zero (``model``), its training (``train``),
  checkpoints and published policies (``policy``), and its checks (``fidelity``, ``mismatch``);
* ``evaluation``: the closed loop (``rollout``), the paper's evaluation of one policy
  (``protocol``), Table II from many (``results``) and intervals over seeds (``stats``);
* ``plots``: one module of figures per subject, on one ``style``;
* ``ui``: meshcat views (``viz``), the notebooks' widgets (``widgets``), the static book's
  explorer (``explorer``) and a quiet kernel manager (``kernels``);
* ``exercises``: the notebooks' exercises, their checks and solutions (``cells``), and the
  solved and student notebooks (``notebooks``);
* ``experiment``: the whole run (``reproduce``), its studies (``study``) and the benchmarks
  (``bench``, ``stop_latency``);
* ``cli``, on top.
"""

__version__ = "0.1.0"
