"""Convert ROS 2 messages to JSON-ready values and resolve message types by name."""

import array
import importlib
import json

try:  # Present in a native ROS 2 install; not published on PyPI.
    from rosidl_runtime_py.convert import message_to_ordereddict as _message_to_ordereddict
except ImportError:  # pragma: no cover - depends on the installation
    _message_to_ordereddict = None

try:
    from rosidl_runtime_py.utilities import get_message as _get_message
except ImportError:  # pragma: no cover - depends on the installation
    _get_message = None


def _is_message(value):
    return hasattr(value, 'get_fields_and_field_types')


def _plain(value):
    """Return value as plain Python (dict, list, str, int, float, bool)."""
    if _is_message(value):
        return {name: _plain(getattr(value, name))
                for name in value.get_fields_and_field_types()}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple, array.array)):
        return [_plain(item) for item in value]
    if hasattr(value, 'tolist'):  # numpy arrays and numpy scalars
        return value.tolist()
    return value


def message_to_dict(msg):
    """
    Return the fields of a ROS 2 message as nested dicts and lists.

    Uses rosidl_runtime_py's message_to_ordereddict when it is installed, else an
    equivalent converter (nested messages become dicts, arrays become lists).
    """
    if _message_to_ordereddict is not None:
        return _plain_json(_message_to_ordereddict(msg))
    return _plain(msg)


def _plain_json(value):
    if isinstance(value, dict):
        return {key: _plain_json(item) for key, item in value.items()}
    return _plain(value)


def message_to_json(msg):
    """Return msg as one line of JSON (no newline inside)."""
    return json.dumps(message_to_dict(msg), separators=(',', ':'))


def _split_type_name(type_name):
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] not in ('msg', 'srv', 'action'):
        raise ValueError(
            f"invalid type name '{type_name}': expected 'package/msg/Type' or 'package/Type'")
    return parts


def get_interface(type_name):
    """
    Return the Python class of an interface type given as 'package/msg/Type'.

    'package/Type' is read as 'package/msg/Type'. Raises ValueError with a one-line reason
    when the name is malformed or the type cannot be imported.
    """
    package, kind, name = _split_type_name(type_name)
    if kind == 'msg' and _get_message is not None:
        try:
            return _get_message(f'{package}/{kind}/{name}')
        except (ValueError, ImportError, AttributeError) as e:
            raise ValueError(f"unknown type '{type_name}': {e}") from None
    try:
        module = importlib.import_module(f'{package}.{kind}')
    except ImportError as e:
        raise ValueError(f"unknown type '{type_name}': {e}") from None
    cls = getattr(module, name, None)
    marker = 'get_fields_and_field_types' if kind == 'msg' else 'Request'
    if cls is None or not hasattr(cls, marker):
        raise ValueError(f"unknown type '{type_name}': no {kind} '{name}' in package "
                         f"'{package}'")
    return cls
