"""bimode-edu: the Bi-MoDe experiment rebuilt in simulation, for teaching.

Modules, from the bottom up:

* the robot and its control: ``robot`` (the OpenManipulator-X scene), ``kinematics``,
  ``gravity`` (the RFOB's model), ``observers`` and ``bilateral`` (four-channel control), ``sim``
  (stepping and recording, the one simulation loop), ``hand`` and ``teleop`` (a simple operator
  and the two teleoperation experiments);
* the task: ``directives`` (levels, conditions, the directive check, level <-> latent command),
  ``whiteboard`` (board, cleaner, ink, pad friction), ``demonstrator`` (the scripted operator),
  ``episode`` (trials at 1 kHz), ``metrics`` (strokes and features);
* the data and the policy: ``artefacts`` (the cache and the file formats), ``storage``,
  ``collect``, ``dataset``, ``model``, ``train``, ``fidelity`` (what the chunks look like,
  teacher-forced);
* the closed loop and the evaluation: ``rollout``, ``evaluation``, ``mismatch``, ``results``,
  ``reproduce`` and ``pool`` (independent jobs on every core);
* figures and tools: ``plots`` (colours, smoothing), ``teleop_plots``, ``task_plots``,
  ``policy_plots``, ``rollout_plots``, ``results_plots``, ``viz`` (meshcat), ``widgets``,
  ``bench``, ``cli``, ``files`` (safe writes, provenance), ``settings``.
"""

__version__ = "0.1.0"
