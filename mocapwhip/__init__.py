"""mocapwhip: from motion capture of whip cracking to whip models and robot trajectories.

Units are SI everywhere inside the package (m, s, rad, N, kg). The planar analyses use the
motion-plane frame: x horizontal (positive towards the target), z up.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
