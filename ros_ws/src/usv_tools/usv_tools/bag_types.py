"""
Message definitions and QoS profiles in the form the rosbag2 format stores them.

The typestore starts from rosbags' ROS 2 Jazzy store; a type it lacks (our
usv_formation_msgs, or any other workspace package) is read from the package's installed
``share/<package>/msg/*.msg`` files, found through the ament index, together with the
packages its fields refer to. The RIHS01 hash rosbags computes from that text equals the one
rosidl generated (the recorder checks it against the publisher's and warns on a mismatch).
"""

from pathlib import Path

from rosbags.interfaces import Nodetype
from rosbags.interfaces import Qos
from rosbags.interfaces import QosDurability
from rosbags.interfaces import QosHistory
from rosbags.interfaces import QosLiveliness
from rosbags.interfaces import QosReliability
from rosbags.interfaces import QosTime
from rosbags.typesys import get_types_from_msg
from rosbags.typesys import get_typestore
from rosbags.typesys import Stores


class TypeNotFound(LookupError):
    """A message type is neither in the typestore nor installed as a .msg file."""


def _package_share(package):
    from ament_index_python.packages import get_package_share_directory
    from ament_index_python.packages import PackageNotFoundError
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError):
        return None


def _referenced_types(fields):
    """Yield every named type the parsed fields of one message refer to."""
    for _, (kind, detail) in fields:
        while kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            (kind, detail), _ = detail
        if kind == Nodetype.NAME:
            yield detail


def _package_types(package):
    """Return the typesdict of every .msg file installed by package (empty if none)."""
    share = _package_share(package)
    types = {}
    if share is None:
        return types
    for path in sorted((share / 'msg').glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(encoding='utf-8'),
                                        f'{package}/msg/{path.stem}'))
    return types


class BagTypestore:
    """A rosbags typestore that learns installed message packages on demand."""

    def __init__(self):
        self.typestore = get_typestore(Stores.ROS2_JAZZY)

    def ensure(self, msgtype):
        """
        Make msgtype (``pkg/msg/Type``) and every type it contains known to the typestore.

        Raises TypeNotFound naming the missing type.
        """
        if msgtype in self.typestore.fielddefs:
            return
        pending = {}
        wanted = [msgtype]
        loaded = set()
        while wanted:
            name = wanted.pop()
            if name in self.typestore.fielddefs or name in pending:
                continue
            package = name.split('/')[0]
            if package in loaded:
                raise TypeNotFound(f"type '{name}' is not installed (no "
                                   f'share/{package}/msg/{name.split("/")[-1]}.msg)')
            loaded.add(package)
            types = _package_types(package)
            if name not in types:
                raise TypeNotFound(f"type '{name}' is not installed (no "
                                   f'share/{package}/msg/{name.split("/")[-1]}.msg)')
            for key, (_, fields) in types.items():
                if key not in self.typestore.fielddefs:
                    pending[key] = types[key]
                    wanted.extend(_referenced_types(fields))
        self.typestore.register(pending)

    def definition(self, msgtype):
        """Return ``(msgdef_text, rihs01)`` of msgtype as rosbag2 stores them."""
        self.ensure(msgtype)
        text, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
        return text, self.typestore.hash_rihs01(msgtype)


def _duration(value):
    nanoseconds = value.nanoseconds
    return QosTime(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)


def qos_from_rclpy(profile):
    """Return the rosbags Qos of an rclpy QoSProfile (an endpoint's offered QoS)."""
    return Qos(
        history=QosHistory[profile.history.name],
        depth=int(profile.depth),
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=_duration(profile.deadline),
        lifespan=_duration(profile.lifespan),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )
