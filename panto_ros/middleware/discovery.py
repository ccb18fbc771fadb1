"""rmw_dds_common's ``ros_discovery_info`` types, for the DDS backend's entry in the ROS 2 graph.

A ROS 2 rmw learns which node owns which reader/writer from one sample per participant on the
DDS topic ``ros_discovery_info`` (rmw_dds_common/msg/ParticipantEntitiesInfo; Jazzy's Gid is
``char[16]``; reliable, transient-local, keep-last 1: rmw_cyclonedds_cpp ``rmw_node.cpp``). The
gids are the DDS GUIDs (rmw_cyclonedds: ``memcpy(gid.data, dds_guid.v, 16)``). Publishing it
makes a DDS-backend node appear in ``ros2 node list`` / ``ros2 node info``; its parameters stay
unreachable (it has no parameter services). These are rmw internals, not messages node code
uses, hence not in :mod:`panto_ros.middleware.msgs`.
"""

from dataclasses import dataclass, field

import cyclonedds.idl.types as types
from cyclonedds.idl import IdlStruct

__all__ = ['DISCOVERY_TOPIC', 'Gid', 'NodeEntitiesInfo', 'ParticipantEntitiesInfo']

DISCOVERY_TOPIC = 'ros_discovery_info'


@dataclass
class Gid(IdlStruct, typename='rmw_dds_common.msg.dds_.Gid_'):
    """rmw_dds_common/msg/Gid (Jazzy): ``char[16] data`` (ROS char = uint8)."""

    data: types.array[types.uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
class NodeEntitiesInfo(IdlStruct, typename='rmw_dds_common.msg.dds_.NodeEntitiesInfo_'):
    """rmw_dds_common/msg/NodeEntitiesInfo."""

    node_namespace: types.bounded_str[256] = ''
    node_name: types.bounded_str[256] = ''
    reader_gid_seq: types.sequence[Gid] = field(default_factory=list)
    writer_gid_seq: types.sequence[Gid] = field(default_factory=list)


@dataclass
class ParticipantEntitiesInfo(IdlStruct,
                              typename='rmw_dds_common.msg.dds_.ParticipantEntitiesInfo_'):
    """rmw_dds_common/msg/ParticipantEntitiesInfo."""

    gid: Gid = field(default_factory=Gid)
    node_entities_info_seq: types.sequence[NodeEntitiesInfo] = field(default_factory=list)
