"""Benchmarks: one command per figure, each printing its figures and the machine.

Run one (``python -m benchmarks.physics``, ``.formation``, ``.mavlink``, ``.offline``,
``.rotorpy_compare``, ``.fleet_scale``, ``.speedup``) or all of them with
``python -m benchmarks.all``, which also writes the tables into ``docs/performance.md``.
Shared machines are noisy: every figure is a median of repeats, and no speed target is a
test, only a number printed here.
"""
