"""The second isolation attempt: a longer window when the first named no class.

An isolation scores the window from ``ISOLATION_HISTORY`` before its detection to
``isolation_delay`` after it. Near the minimum detectable fault the residual over
that short a window may stand out too little (``found < 0.5`` in
:mod:`fdi.isolate.isolator`): the first attempt names no class. The diagnosis then
isolates once more, on the window from the same start to

    t_2 = t_det + SECOND_WINDOW · isolation_delay

the same healthy reference before the detection and ``SECOND_WINDOW`` times as much
of the fault after it, with the torque test averaged (``averaged`` of
:meth:`fdi.isolate.Isolator.stages`)::

    z_j = max(rms_j, |mean_j| sqrt(n_eff)) / sigma_j,    n_eff = n K dt / 2

``mean_j`` and ``rms_j`` of the residual's change over the ``n`` samples after the
detection, ``sigma_j`` the reference's robust spread, ``n_eff`` the independent
samples of the observer-filtered residual (gain ``K``). A constant torque near the
detectable size leaves an RMS of about ``1.5 - 2 sigma`` however long the window
(the bar is ``z_torque = 2``), while its mean over ``n_eff`` samples stands out by
``sqrt(n_eff)`` (2.2 over 101 samples at ``K dt = 0.1``); the detection has already
found it, and the class and margin come from the same fits as the first attempt's,
so a doubtful class is reported low confidence. The second attempt's result is
reported as its own event (its time ``t_2``, its confidence and margin, ``attempt =
2``); the first's "not isolated" stays in the run's events as what was known at
``t_det + isolation_delay``.

It does not run when:

- the first attempt named a class (low confidence or not: its class is reported);
- another detection of the row opened an isolation after the first's detection and
  at or before ``t_2`` (that isolation's window holds the same fault);
- the row was re-based after the first's detection (the residual's baseline changed
  inside the window: the detectors restart, and a later detection opens its own);
- the run ended before any sample after the first window (nothing more to read).

A run ending between ``t_det + isolation_delay`` and ``t_2`` isolates on the samples
there are, as a first attempt does.
"""

from __future__ import annotations

__all__ = ["FIRST", "SECOND", "SECOND_WINDOW", "second_steps"]

#: The second attempt's time after the detection, in multiples of the first's.
SECOND_WINDOW = 2

#: The attempt numbers of :attr:`fdi.monitor.IsolationEvent.attempt`.
FIRST = 1
SECOND = 2


def second_steps(delay_steps: int) -> int:
    """Steps from the detection to the second attempt's window end: ``SECOND_WINDOW · delay``.

    Args:
        delay_steps: The first attempt's steps after the detection (``isolation_delay / dt``,
            at least 1).

    Raises:
        ValueError: If ``delay_steps`` is below 1.
    """
    if delay_steps < 1:
        raise ValueError(f"the first window needs >= 1 step after the detection, got {delay_steps}")
    return SECOND_WINDOW * delay_steps
