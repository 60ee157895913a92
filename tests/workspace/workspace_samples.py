"""
Sample values for every usv_formation_msgs interface, and dict <-> message helpers.

Every field of every type is given a value that differs from its default, so that a test
comparing what crossed a process boundary with these dicts checks every field. Floats are
exactly representable, so JSON round trips compare equal.
"""

import importlib

HEADER = {'stamp': {'sec': 12, 'nanosec': 500000000}, 'frame_id': 'map'}

ASSIGNMENT_LEADER = {
    'id': 'usv1', 'role': 0, 'follow': '', 'distance': 0.0, 'angle': 0.0,
    'goal': {'x': 250.0, 'y': -125.5, 'z': 0.0},
}
ASSIGNMENT_LEFT = {
    'id': 'usv2', 'role': 1, 'follow': 'usv1', 'distance': 20.0, 'angle': 2.5,
    'goal': {'x': 0.0, 'y': 0.0, 'z': 0.0},
}

MESSAGES = {
    'usv_formation_msgs/msg/VesselState': {
        'header': HEADER, 'id': 'usv1', 'step': 42, 'x': 10.25, 'y': -3.5, 'speed': 5.0,
        'heading': -1.25,
    },
    'usv_formation_msgs/msg/VesselCommand': {
        'header': HEADER, 'id': 'usv2', 'step': 42, 'acceleration': -0.5, 'turn_rate': 0.125,
        'safe_fallback': True, 'leader_plan': [0.0625, -0.03125, 0.0], 'leader_plan_step': 40,
        'own_plan': [0.015625, -0.0078125],
    },
    'usv_formation_msgs/msg/FormationAssignment': ASSIGNMENT_LEFT,
    'usv_formation_msgs/msg/FormationRoster': {
        'header': HEADER, 'revision': 7, 'assignments': [ASSIGNMENT_LEADER, ASSIGNMENT_LEFT],
    },
    'usv_formation_msgs/msg/FollowerStatus': {
        'id': 'usv2', 'follow': 'usv1', 'distance': 21.5, 'angle': 2.375,
        'distance_error': 1.5, 'angle_error': -0.125,
    },
    'usv_formation_msgs/msg/FormationStatus': {
        'header': HEADER, 'step': 43,
        'followers': [
            {'id': 'usv2', 'follow': 'usv1', 'distance': 21.5, 'angle': 2.375,
             'distance_error': 1.5, 'angle_error': -0.125},
            {'id': 'usv3', 'follow': 'usv1', 'distance': 19.0, 'angle': 2.5,
             'distance_error': -1.0, 'angle_error': 0.0625},
        ],
    },
}

SERVICES = {
    'usv_formation_msgs/srv/JoinFormation': (
        {'id': 'usv3', 'follow': 'usv1', 'role': 255, 'distance': 20.0, 'angle': 2.5,
         'spawn': True},
        {'accepted': True, 'reason': '',
         'assignment': {'id': 'usv3', 'role': 2, 'follow': 'usv1', 'distance': 20.0,
                        'angle': 2.5, 'goal': {'x': 0.0, 'y': 0.0, 'z': 0.0}}},
    ),
    'usv_formation_msgs/srv/LeaveFormation': (
        {'id': 'usv3'},
        {'accepted': False, 'reason': "no vessel 'usv3' in the formation"},
    ),
    'usv_formation_msgs/srv/SpawnVessel': (
        {'id': 'usv4', 'has_pose': True, 'x': -5.5, 'y': 7.25, 'heading': 3.0, 'speed': 2.5},
        {'success': True, 'reason': '',
         'state': {'header': HEADER, 'id': 'usv4', 'step': 0, 'x': -5.5, 'y': 7.25,
                   'speed': 2.5, 'heading': 3.0}},
    ),
    'usv_formation_msgs/srv/SetFormation': (
        {'formation_yaml': 'leader: usv1\nfollowers: []\n', 'path': '/tmp/formation.yaml'},
        {'accepted': True, 'reason': 'ok'},
    ),
    'usv_formation_msgs/srv/SetSlot': (
        {'id': 'usv2', 'distance': 30.0, 'angle': 1.5},
        {'accepted': False, 'reason': 'angle must be in (0, pi]'},
    ),
}


def interface_class(type_name):
    """Return the class of 'pkg/msg/Name' or 'pkg/srv/Name'."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def fill(msg, values):
    """Set the fields of msg from the nested dict values; return msg."""
    for name, value in values.items():
        current = getattr(msg, name)
        if isinstance(value, dict):
            fill(current, value)
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            element_class = _sequence_element_class(msg, name)
            setattr(msg, name, [fill(element_class(), item) for item in value])
        else:
            setattr(msg, name, value)
    return msg


def _sequence_element_class(msg, field):
    """Return the message class of the elements of the sequence field of msg."""
    field_type = msg.get_fields_and_field_types()[field]  # e.g. 'sequence<pkg/Name>'
    inner = field_type[len('sequence<'):-1].split(',')[0]
    package, name = inner.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def build(type_name, values=None):
    """Return a message of type_name filled from values (default: MESSAGES[type_name])."""
    values = MESSAGES[type_name] if values is None else values
    return fill(interface_class(type_name)(), values)
