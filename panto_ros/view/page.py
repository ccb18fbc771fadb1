"""What the browser page shows: the values it plots, taken from decoded panto messages.

Each tick (``--page-rate``, 50 Hz by default) the server decodes the newest message that arrived
on each of these topics since the last tick and sends the page one JSON object
``{"series": {name: [t_s, value], ...}, "text": {name: {"t": t_s, "value": str, "level": int}}}``
with sim time ``t_s`` = the message's ``header.stamp`` [s]. That is point decimation (the newest
sample of every 20 ms): the 1 kHz data stay full-rate in the bag and on the Foxglove channels
with ``--full-rate``.

Series (units SI, as on the topics): ``F_c`` [N] contact force, ``F_d`` [N] damper force
(measured on a bench), ``F_d_model`` [N] the virtual model's damper force when a topic carries it
(``--model-force-topic``), ``x`` [m] damper stroke from mid-stroke, ``period_p99`` and
``rtt_p99`` [s] of the realtime loop (``/panto/sim/timing``, 1 Hz), ``bench_delay`` [s].
Text: ``sim`` and ``bench`` state (DiagnosticStatus message and level) and ``fault``.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from panto_ros.middleware import topics

__all__ = ['extractors', 'SERIES', 'TEXTS', 'DEFAULT_TOPICS']

#: Plotted series: name -> (label, unit).
SERIES = {
    'F_c': ('contact force F_c', 'N'), 'F_d': ('damper force F_d', 'N'),
    'F_d_model': ('model damper force', 'N'), 'x': ('stroke x', 'm'),
    'period_p99': ('loop period p99', 's'), 'rtt_p99': ('round trip p99', 's'),
    'bench_delay': ('bench loop delay', 's'),
}
#: Topics served by default: what the page shows (+ temperature and e-stop). Each subscriber
#: costs the publishers one more delivery per sample, so the other 1 kHz topics (framework, head,
#: catenary, /clock) are served only when asked (``--topics all``).
DEFAULT_TOPICS = tuple(spec.name for spec in (
    topics.CONTACT_FORCE, topics.DAMPER_FORCE, topics.DAMPER_KINEMATICS, topics.SIM_STATUS,
    topics.SIM_TIMING, topics.BENCH_STATUS, topics.BENCH_TEMPERATURE, topics.BENCH_FAULT,
    topics.BENCH_DELAY, topics.ESTOP))
#: Text read-outs: name -> label.
TEXTS = {'sim': 'simulation', 'bench': 'bench link', 'fault': 'bench fault'}


def _stamp_s(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _force(name: str) -> Callable[[Any], dict]:
    return lambda m: {'series': {name: [_stamp_s(m), float(m.wrench.force.z)]}}


def _stroke(m: Any) -> dict:
    names = list(m.name)
    return {'series': {'x': [_stamp_s(m), float(m.position[names.index('x')])]}} if 'x' in names else {}


def _values(m: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in m.status[0].values} if m.status else {}


def _status(name: str, sim_stamped: bool = True) -> Callable[[Any], dict]:
    def extract(m: Any) -> dict:
        if not m.status:
            return {}
        st = m.status[0]
        state = _values(m).get('state', '')
        text = f'{state}: {st.message}' if state and state != st.message else st.message
        return {'text': {name: {'t': _stamp_s(m) if sim_stamped else None, 'value': text,
                                'level': int(st.level)}}}
    return extract


def _timing(m: Any) -> dict:
    vals, t = _values(m), _stamp_s(m)
    return {'series': {k: [t, float(vals[k])] for k in ('period_p99', 'rtt_p99') if k in vals}}


def extractors(model_force_topic: str = '') -> dict[str, Callable[[Any], dict]]:
    """Topic -> function(decoded message) -> part of the page's tick object."""
    table: dict[str, Callable[[Any], dict]] = {
        topics.CONTACT_FORCE.name: _force('F_c'),
        topics.DAMPER_FORCE.name: _force('F_d'),
        topics.DAMPER_KINEMATICS.name: _stroke,
        topics.SIM_STATUS.name: _status('sim'),
        topics.SIM_TIMING.name: _timing,
        # the bridge stamps its status with its own (wall) clock: shown at the latest sim time
        topics.BENCH_STATUS.name: _status('bench', sim_stamped=False),
        # std_msgs/String and Float64 have no header: shown at the latest sim time seen.
        topics.BENCH_FAULT.name: lambda m: {'text': {'fault': {'t': None, 'value': m.data,
                                                               'level': 2 if m.data else 0}}},
        topics.BENCH_DELAY.name: lambda m: {'series': {'bench_delay': [None, float(m.data)]}},
    }
    if model_force_topic:
        table[model_force_topic] = _force('F_d_model')
    return table
