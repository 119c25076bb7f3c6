"""The NimbRo open-loop gait with the Fused Feedback mechanisms (thesis Ch. 3), in pure Python/numpy.

- :mod:`mfgait.gait.fused`: fused angles (pitch, roll, yaw, hemisphere) and their inverse;
- :mod:`mfgait.gait.filters`: mean filter, least-squares slope, deadbands, half-life integrator;
- :mod:`mfgait.gait.feedback`: expected fused angles and the PID vector e in R^6;
- :mod:`mfgait.gait.gains`: the 5x6 gain matrix with its named gains and the five corrective actions;
- :mod:`mfgait.gait.config`, :mod:`~mfgait.gait.control`, :mod:`~mfgait.gait.motion`,
  :mod:`~mfgait.gait.poses`, :mod:`~mfgait.gait.engine`: control interface, motion pattern generator in
  the abstract leg space, leg interface with the analytic IK, and the per-tick engine;
- :mod:`mfgait.gait.trial_log`: the log of one trial, shared by simulation and real robot.

No simulator is imported here.
"""
