"""Small helpers shared by the node programs: model parameters from node parameters, messages.

Nothing here branches on the middleware backend: messages are built from the classes the node
returns (``node.msg_type``) and filled field by field.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

from panto_ros.middleware import set_stamp, stamp_to_ns
from panto_ros.middleware.cdr import JointStateDecoder
from panto_ros.model.params import PantographParams, load_params

#: Parameters every physics node declares (``params_file`` '' = the packaged set).
MODEL_PARAMETERS: dict[str, Any] = {
    'params_file': '',          # pantograph parameter YAML ('' = config/pantograph.yaml)
    'case': 2,                  # damper case 1|2|3 (the paper's)
    'scenario': 'operating',    # raising | operating | lowering | force_pulse | displacement_pulse
    'speed_kmh': -1.0,          # train speed [km/h]; negative = the scenario's
    'pantograph_model': '',     # parameter-override file written by `panto diagnose --level pantograph`
}


def model_params(node: Any) -> PantographParams:
    """Load the pantograph parameters named by the node's parameters (validated)."""
    path = node.get_parameter('params_file') or None
    params = load_params(path, case=int(node.get_parameter('case')))
    extra = node.get_parameter('pantograph_model')
    if extra:
        from panto_ros.analysis.diagnose_pantograph import load_pantograph_model
        params = load_pantograph_model(extra, params)
    return params


def speed_or_none(node: Any) -> float | None:
    """Speed parameter [km/h], or None for the scenario's own."""
    v = float(node.get_parameter('speed_kmh'))
    return None if v < 0 else v


def stamp_ns(t: float) -> int:
    """Simulation time [s] to an integer ns stamp (exact for multiples of 1 ms)."""
    return int(round(t * 1e9))


def joint_state(cls: type, t_ns: int, names: list[str], position: Iterable[float],
                velocity: Iterable[float] = (), effort: Iterable[float] = ()) -> Any:
    """A filled sensor_msgs/JointState."""
    msg = cls()
    set_stamp(msg.header.stamp, t_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def wrench_z(cls: type, t_ns: int, fz: float, frame_id: str = '') -> Any:
    """A geometry_msgs/WrenchStamped with only force.z set [N]."""
    msg = cls()
    set_stamp(msg.header.stamp, t_ns)
    msg.header.frame_id = frame_id
    msg.wrench.force.z = float(fz)
    return msg


def _set_level(status: Any, level: int) -> None:
    """Set DiagnosticStatus.level: rclpy's ``byte`` fields take bytes (its OK constant is b'\\x00')."""
    status.level = bytes([level]) if isinstance(getattr(type(status), 'OK', 0), bytes) else level


def diagnostic(node: Any, t_ns: int, name: str, level: int, message: str,
               values: Mapping[str, Any]) -> Any:
    """A diagnostic_msgs/DiagnosticArray with one status (level 0 OK, 1 WARN, 2 ERROR)."""
    Array = node.msg_type('diagnostic_msgs/msg/DiagnosticArray')
    Status = node.msg_type('diagnostic_msgs/msg/DiagnosticStatus')
    KeyValue = node.msg_type('diagnostic_msgs/msg/KeyValue')
    arr = Array()
    set_stamp(arr.header.stamp, t_ns)
    st = Status()
    _set_level(st, level)
    st.name = name
    st.message = message
    st.hardware_id = 'panto_ros'
    kvs = []
    for k, v in values.items():
        kv = KeyValue()
        kv.key = str(k)
        kv.value = f'{v:.9g}' if isinstance(v, float) else str(v)
        kvs.append(kv)
    st.values = kvs
    arr.status = [st]
    return arr


def header_ns(msg: Any) -> int:
    """Stamp of a stamped message [ns]."""
    return stamp_to_ns(msg.header.stamp)


class JointInput:
    """One joint of a sensor_msgs/JointState input taken as bytes (a 1 kHz stream).

    ``read(data)`` gives ``(stamp [ns], values)``, the joint's entry of each field named in
    ``fields`` ('position', 'velocity', 'effort'), or None after logging why the sample is
    ignored (bytes that do not decode, no such joint, a field too short). Each input keeps its
    own :class:`~panto_ros.middleware.cdr.JointStateDecoder` (its layout cache).
    """

    _FIELDS = {'position': 2, 'velocity': 3, 'effort': 4}      # in JointStateView

    def __init__(self, logger: Any, what: str, joint: str, fields: tuple[str, ...]) -> None:
        self._logger, self._what, self._joint = logger, what, joint
        self._at = tuple(self._FIELDS[f] for f in fields)
        self._decode = JointStateDecoder()

    def read(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        try:
            msg = self._decode(data)
        except ValueError as err:
            self._logger.error(f'{self._what}: {err}: ignored')
            return None
        try:
            i = msg.name.index(self._joint)
            return msg.stamp_ns, tuple([msg[f][i] for f in self._at])
        except (ValueError, IndexError):
            self._logger.error(f"{self._what} without a '{self._joint}' joint: ignored")
            return None
