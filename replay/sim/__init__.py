"""The simulator: the planar arm model, the closed loop with faults, and its runs written as ros2 MCAP logs."""
