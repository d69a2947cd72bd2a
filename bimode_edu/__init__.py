"""bimode-edu: the Bi-MoDe experiment rebuilt in simulation, for teaching.

Modules: ``robot`` (the OpenManipulator-X scene), ``observers`` and ``bilateral`` (four-channel
control), ``gravity`` (the RFOB's model), ``sim`` (stepping and recording), ``hand`` and
``teleop`` (a simple operator and the two teleoperation experiments); the wiping task:
``whiteboard`` (board, cleaner, ink, pad friction), ``demonstrator`` (the scripted operator),
``episode`` (trials at 1 kHz), ``metrics`` (strokes and features); ``viz`` (meshcat),
``plots`` and ``task_plots``, ``widgets``, ``bench`` and ``cli``.
"""

__version__ = "0.1.0"
