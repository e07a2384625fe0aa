"""An emulator of the UR e-Series controller's network interfaces around the simulated UR5e.

ur-rtde (the real client library) connects to it as to a robot: the dashboard server, RTDE
protocol 2, the script ports with ur-rtde's register-mailbox control script, and the
Robotiq URCap socket, driving the project's simulated arm, sensor, gripper and the
scenario's person on the emulator's own 500 Hz clock. See :mod:`handover.emulator.emulator`
and ``handover ur-emulator --help``.
"""
