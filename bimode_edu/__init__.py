"""bimode-edu: the Bi-MoDe experiment rebuilt in simulation, for teaching.

Modules: ``robot`` (the OpenManipulator-X scene), ``observers`` and ``bilateral`` (four-channel
control), ``gravity`` (the RFOB's model), ``sim`` (stepping and recording), ``hand`` and
``teleop`` (a simple operator and the two teleoperation experiments); the wiping task:
``whiteboard`` (board, cleaner, ink, pad friction), ``demonstrator`` (the scripted operator),
``episode`` (trials at 1 kHz), ``metrics`` (strokes and features); the data and the policy:
``storage``, ``collect``, ``dataset``, ``model``, ``train``, ``fidelity`` (what the chunks look
like, teacher-forced); the closed loop and the evaluation: ``rollout``, ``evaluation``,
``mismatch``, ``results``, ``reproduce`` and ``pool`` (independent jobs on every core); figures
and tools: ``viz`` (meshcat), ``plots``, ``task_plots``, ``policy_plots``, ``rollout_plots``,
``results_plots``, ``widgets``, ``bench``, ``cli``, ``files``, ``settings``.
"""

__version__ = "0.1.0"
