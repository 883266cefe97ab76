"""Defaults of the simulated fleet that ``sitl-fleet --help`` and ``gcs simulate --help`` show.

Plain numbers, so that the command lines show them without loading the physics (numba).
"""

# Physics and control step rate of the quadrotor model, Hz of sim time.
DEFAULT_PHYSICS_HZ = 400.0
# Sim time / wall time of a paced fleet.
DEFAULT_SPEEDUP = 1.0
# How the autopilots boot (sitl_sim.boot): the firmware's steps within about a second, at its measured
# times, or ready at once.
BOOT_CHOICES = ("short", "firmware", "instant")
DEFAULT_BOOT = "short"
# How sitl-fleet packs its high-rate telemetry (sitl_sim.frame_batch): for the whole fleet at once, or
# message by message through pymavlink.
CODEC_CHOICES = ("batch", "pymavlink")
DEFAULT_CODEC = "batch"
