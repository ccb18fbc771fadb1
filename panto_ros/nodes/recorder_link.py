"""sim_node's side of the recorder: readiness before the first step, back-pressure in lockstep,
losses reported in realtime.

recorder_node publishes ``/panto/recorder/status`` at 10 Hz (:mod:`panto_ros.nodes.recorder_node`):
``written_until_ns`` (sim time up to which every 1 kHz topic is written to the bag),
``lost_steps`` (steps missing from its 1 kHz topics) and ``unmatched`` (the topics it records
that have no matched publisher yet).  With it:

* **readiness** -- sim_node starts stepping only when each of its own publishers has the
  recorder matched (``wait_for_subscribers`` readers beyond the graph's own: damper on the
  kinematics, catenary on ``/clock``) and, if the recorder publishes a status, when the
  recorder reports every sim_node topic and the topics sim_node subscribes to (damper force,
  catenary stiffness) as matched on its side too (a writer sees a reader before the reader has
  matched the writer, and samples written in between are lost to it).  A recorder without a
  status (``ros2 bag record``) is waited for through sim_node's own publishers only, plus
  :data:`STATUS_WAIT_S`.
* **back-pressure (lockstep)** -- a step is not requested while it is more than
  :data:`MAX_LEAD_STEPS` (at most half the recorder's ``queue_depth``, which it reports) ahead
  of ``written_until_ns``: the recorder's KEEP_LAST reader queues never hold more than half their
  depth, so nothing is overwritten however slow the host or the disk makes the recorder, and a
  SIGKILL of the recorder loses at most that lead plus its flush interval.  No progress for
  :data:`STALL_TIMEOUT_S` while waiting is a fault (the safe state, naming the recorder).
* **losses (realtime)** -- the loop does not wait; ``recorder_lost_steps`` goes into
  ``/panto/sim/status`` and into sim_node's last log line.
"""
from __future__ import annotations

import time
from typing import Any

from panto_ros.middleware import topics

__all__ = ['RecorderLink', 'MAX_LEAD_STEPS', 'STALL_TIMEOUT_S', 'STATUS_WAIT_S']

MAX_LEAD_STEPS = 500
"""Steps sim_node may run ahead of what the recorder wrote (lockstep): half the recorder's
default reader depth of 1000."""
STALL_TIMEOUT_S = 5.0
"""Wall time [s] without recorder progress, while sim_node waits for it, before the safe state."""
STATUS_WAIT_S = 3.0
"""Wall time [s] to wait for a first recorder status once sim_node's publishers have the
recorder matched (a recorder without one, e.g. ``ros2 bag record``, then goes without
back-pressure)."""

#: Topics sim_node subscribes to: the recorder must have their publishers matched too.
_INPUTS = (topics.DAMPER_FORCE.name, topics.CATENARY_STIFFNESS.name)


class RecorderLink:
    """Follows ``/panto/recorder/status`` for sim_node.

    Parameters
    ----------
    node : Node
        sim_node's node (the subscription is served by its own spin: 10 Hz, three key/values).
    readers : int
        ``wait_for_subscribers``: recorders expected on every sim_node topic (0 = none: every
        method is a no-op).
    """

    def __init__(self, node: Any, readers: int) -> None:
        self.readers = int(readers)
        self.seen = False
        self.written_until_ns = -1
        self.lost_steps = 0
        self.unmatched: set[str] = set()
        self.queue_depth = 2 * MAX_LEAD_STEPS
        self._progress_wall = time.monotonic()
        self._pubs_ok_since: float | None = None
        if self.readers > 0:
            node.create_subscription(topics.RECORDER_STATUS.type, topics.RECORDER_STATUS.name,
                                     self._on_status, qos=topics.RECORDER_STATUS.qos)

    def _on_status(self, msg: Any) -> None:
        values = {kv.key: kv.value for st in msg.status for kv in st.values}
        try:
            until = int(values.get('written_until_ns', -1))
            self.lost_steps = int(values.get('lost_steps', 0))
            self.queue_depth = int(values.get('queue_depth', 2 * MAX_LEAD_STEPS))
        except ValueError:
            return
        self.unmatched = set(filter(None, values.get('unmatched', '').split(',')))
        if until != self.written_until_ns:
            self.written_until_ns = until
            self._progress_wall = time.monotonic()
        self.seen = True

    def ready(self, pubs: dict[str, Any], publish_clock: bool) -> bool:
        """Whether the recorder has matched everything (see the module docstring); True when
        no recorder is expected."""
        if self.readers <= 0:
            return True
        base = {topics.DAMPER_KINEMATICS.name: 1, topics.CLOCK.name: 1 if publish_clock else 0}
        if not all(p.matched_count() >= base.get(name, 0) + self.readers
                   for name, p in pubs.items() if name != topics.CLOCK.name or publish_clock):
            self._pubs_ok_since = None
            return False
        if self._pubs_ok_since is None:
            self._pubs_ok_since = time.monotonic()
        if self.seen:   # the recorder's own (reader-side) view: discovery is asymmetric
            wanted = {*_INPUTS, *(n for n in pubs if n != topics.CLOCK.name or publish_clock)}
            return not wanted & self.unmatched
        return time.monotonic() - self._pubs_ok_since > STATUS_WAIT_S

    def wait_caught_up(self, node: Any, t_ns: int, h: float, lead_steps: int = MAX_LEAD_STEPS) -> str:
        """Lockstep: spin until the recorder has written up to ``lead_steps`` before ``t_ns``
        (0 at the end of a run: everything).

        Returns
        -------
        str
            '' when caught up (or no recorder status is followed), else the fault (stalled).
        """
        if not self.seen:
            return ''
        lead_ns = int(min(lead_steps, self.queue_depth // 2) * h * 1e9)
        if t_ns - self.written_until_ns <= lead_ns:
            return ''
        while node.ok() and t_ns - self.written_until_ns > lead_ns:
            if time.monotonic() - self._progress_wall > STALL_TIMEOUT_S:
                return (f'recorder stopped writing: the bag holds every step up to '
                        f't = {self.written_until_ns * 1e-9:.3f} s and nothing more for '
                        f'{STALL_TIMEOUT_S:g} s')
            node.spin_once(0.002)
        return ''

    def status_values(self) -> dict[str, Any]:
        """Key/values for ``/panto/sim/status`` (empty when no recorder status is followed)."""
        if not self.seen:
            return {}
        return {'recorder_lost_steps': self.lost_steps,
                'recorder_written_until': self.written_until_ns * 1e-9}
