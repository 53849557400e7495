"""The executable profile: one ``Trajectory`` type (``trajectory``), TOPP-RA retiming
(``retime``), Ruckig jerk-limited smoothing at the controller cycle (``smooth``), the
point-to-point move (``ptp``) and the row-by-row check of a setpoint table (``tables``).

Knows nothing of the OCP: imports ``models`` only.
"""
