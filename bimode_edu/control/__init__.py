"""The robot and its control: the OpenManipulator-X scene, kinematics, the gravity model, the
DOB/RFOB observers, four-channel bilateral control, the simulation loop, and the teleoperation
experiments."""
