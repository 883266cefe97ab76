"""The formation law of sections II-IV: potentials, forces, the reference each vehicle tracks, one control tick. Pure numpy/numba, no I/O."""
