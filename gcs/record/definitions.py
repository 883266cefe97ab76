"""One definition of each word a flight's metrics, its summary, the dashboard and the paper's
reproduction use: steady, settled, gathered, reached. Pure numpy.

Each word is a function of a run's samples here, and :data:`WORDS` is the sentence that
defines it, quoted by ``gcs simulate``'s and ``gcs run``'s summary and by
``docs/paper-reproduction.md``. :mod:`gcs.record.metrics` applies them to every tick of a
flight (and to the flight so far, for the dashboard), :mod:`gcs.paper.flight_analysis` to its
downsampled trajectory: the same word, the same rule, so a time they report differs only by
the sampling (at most one trajectory interval).

Arrays: ``t_s`` (T,) sample times, s, increasing; ``pairs_m`` (T, P) the distance of every pair
of vehicles (``np.triu_indices`` order, the leader's pairs included) at each sample, m, NaN
where a vehicle of the pair was inactive (a pair that is NaN at the end is not tracked; NaN
elsewhere counts as out of the band).
"""
from __future__ import annotations

import math

import numpy as np

DEFAULT_SETTLE_BAND_M = 1.0  # a pair distance "stays" while within this of its reference value
# A formation settled only if it then stayed so at least this long before the end of the run:
# the paper's swarms settle some 100-200 s into their 1000 s runs, so a band first reached
# in a run's last 100 s is a formation still moving, not a settled one.
DEFAULT_SETTLE_HOLD_S = 100.0
DEFAULT_STEADY_WINDOW_S = 100.0  # the window of "steady", as long as the hold of "settled"
DEFAULT_REACH_M = 1.0
DEFAULT_ALTITUDE_CAPTURE_M = 0.5  # a vehicle has arrived at z_d within this


def first_time(t_s: np.ndarray, mask: np.ndarray) -> float | None:
    """The first time at which ``mask`` holds (None: never)."""
    hits = np.flatnonzero(mask)
    return float(t_s[hits[0]]) if hits.size else None


def holds_from(t_s: np.ndarray, mask: np.ndarray) -> float | None:
    """The first time from which ``mask`` holds to the end (None: it does not hold at the end)."""
    if mask.size == 0 or not mask[-1]:
        return None
    misses = np.flatnonzero(~mask)
    return float(t_s[misses[-1] + 1]) if misses.size else float(t_s[0])


def within_band(pairs_m: np.ndarray, reference_m: np.ndarray, band_m: float) -> np.ndarray:
    """(T,) bool: every pair tracked (finite in ``reference_m``) is within ``band_m`` of it; False without one."""
    tracked = np.isfinite(reference_m)
    if not tracked.any():
        return np.zeros(pairs_m.shape[0], dtype=bool)
    return (np.abs(pairs_m[:, tracked] - reference_m[tracked]) <= band_m).all(axis=1)  # NaN counts as outside


def settled_time_s(t_s: np.ndarray, pairs_m: np.ndarray, *, band_m: float = DEFAULT_SETTLE_BAND_M,
                   hold_s: float = DEFAULT_SETTLE_HOLD_S) -> float | None:
    """**Settled**: the first sample time from which every pair distance stays within ``band_m``
    of its final value to the end, provided that lasts at least ``hold_s``; None without pairs
    or when it did not settle within the run."""
    if pairs_m.shape[0] == 0 or pairs_m.shape[1] == 0:
        return None
    return settled_from(t_s, within_band(pairs_m, pairs_m[-1], band_m), hold_s=hold_s)


def settled_from(t_s: np.ndarray, within_final: np.ndarray, *, hold_s: float = DEFAULT_SETTLE_HOLD_S) -> float | None:
    """:func:`settled_time_s` from its (T,) mask, every pair within the band of its final value at
    each sample (:func:`within_band` against the last sample): for a history kept in blocks."""
    settled_at = holds_from(t_s, within_final)
    if settled_at is None or t_s[-1] - settled_at < hold_s - 1e-9:
        return None
    return settled_at


def steady(pairs_m: np.ndarray, *, band_m: float = DEFAULT_SETTLE_BAND_M) -> bool:
    """**Steady** over the samples given (a window): every pair distance tracked at the window's
    start stays within ``band_m`` of its value there (False without such a pair)."""
    return bool(pairs_m.shape[0] and within_band(pairs_m, pairs_m[0], band_m).all())


def first_steady_time_s(t_s: np.ndarray, pairs_m: np.ndarray, *, band_m: float = DEFAULT_SETTLE_BAND_M,
                        window_s: float = DEFAULT_STEADY_WINDOW_S) -> float | None:
    """**Stable at** (the paper's "starts set stable"): the first t at which the formation is
    :func:`steady` over ``[t, t + window_s]``; None without pairs or if never."""
    if pairs_m.shape[1] == 0:
        return None
    # Window ends by time, not by sample count: the last sample may be closer than the interval.
    ends = np.searchsorted(t_s, t_s + window_s - 1e-9)
    for k in np.flatnonzero(ends < len(t_s)):
        if steady(pairs_m[k:ends[k] + 1], band_m=band_m):
            return float(t_s[k])
    return None


def connected_mask(distances_m: np.ndarray, radius_m: float, leader: int) -> np.ndarray:
    """**Gathered** at each sample, (T,) bool: the ``radius_m`` (r^α) proximity graph of the fleet
    is connected, every member reaching the leader through vehicles each within ``radius_m`` of
    the next. ``distances_m`` (T, N, N), m. Reachability by repeated squaring, all samples at once."""
    n = distances_m.shape[1]
    reach = (distances_m <= radius_m).astype(np.int64)  # includes the diagonal
    for _ in range(max(1, math.ceil(math.log2(max(n, 2))))):
        reach = (reach @ reach > 0).astype(np.int64)
    return reach[:, leader, :].all(axis=1)


def words(*, r_alpha_m: float, band_m: float = DEFAULT_SETTLE_BAND_M, hold_s: float = DEFAULT_SETTLE_HOLD_S,
          window_s: float = DEFAULT_STEADY_WINDOW_S, reach_m: float = DEFAULT_REACH_M) -> dict[str, str]:
    """Each word's definition as a sentence, with its numbers."""
    return {
        "gathered": f"the r^α graph of the fleet (leader included; an edge wherever two vehicles are within "
                    f"r^α = {r_alpha_m:g} m) is connected, i.e. every member reaches the leader through a chain of "
                    f"vehicles each within r^α of the next",
        "steady": f"over a window, every pair distance (the leader's pairs included) stays within {band_m:g} m of "
                  f"its value at the window's start",
        "stable at": f"the first t at which the formation is steady over the next {window_s:g} s",
        "settled": f"the first time from which every pair distance (the leader's pairs included) stays within "
                   f"{band_m:g} m of its final value, if that lasts at least {hold_s:g} s before the end of the run; "
                   f"\"never\" otherwise",
        "reached": f"the first time the leader is within {reach_m:g} m of the target",
    }
