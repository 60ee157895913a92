"""Declared, validated node parameters: descriptors, checks, and where a node reacts to a set.

As in ros2/demos: every parameter is declared with a ParameterDescriptor (description,
read-only flag, range); a set is validated in the on-set callback (a refused set keeps the
old value and answers with the reason) and its side effects run in the post-set callback,
once the new values are in place. Every refusal through the parameter services names the
parameter, including those rclpy gives itself (a wrong type, an undeclared name).
"""

import math
import sys

from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import IntegerRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter


class ParameterError(ValueError):
    """A parameter value the node cannot start with; the message names the parameter."""


def descriptor(description, read_only=False, float_range=None, integer_range=None):
    """Return a ParameterDescriptor; ranges are ``(low, high)`` and rclpy enforces them on set."""
    result = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        result.floating_point_range = [FloatingPointRange(
            from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0)]
    if integer_range is not None:
        result.integer_range = [IntegerRange(
            from_value=int(integer_range[0]), to_value=int(integer_range[1]), step=0)]
    return result


class ValidatedParameters:
    """Declares a node's parameters and refuses bad values at start and on set.

    ``checks`` maps a parameter name to ``check(value, values) -> reason or None``, where
    ``values`` holds every parameter's value after the change. A refused set keeps the old
    value and answers with the reason. After an accepted set, ``values`` holds the new values
    and ``on_change(names)`` runs (rclpy's post-set callback). ``values`` is updated in place,
    so a node may keep a reference to it.
    """

    def __init__(self, node, on_change=None):
        self.node = node
        self.checks = {}
        self.on_change = on_change
        self.values = {}
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)
        # The parameter services (ros2 param set, rqt) call the node's set_parameters_atomically
        # once per request. rclpy answers a wrong type without naming the parameter, and for an
        # undeclared name raises an exception listing the names after the first undeclared one
        # (its check consumes the generator it then lists), while an empty name passes as
        # declared; the service turns that exception into a refusal that names nothing.
        self._rclpy_set_atomically = node.set_parameters_atomically
        node.set_parameters_atomically = self._set_atomically
        # A ParameterValue type code rclpy does not know (11..255) makes its services raise
        # ValueError inside the executor, which ends the node: refuse those before rclpy.
        for srv in node.services:
            if srv.srv_name in (f'{node.get_name()}/set_parameters',
                                f'{node.get_name()}/set_parameters_atomically'):
                srv.callback = _refusing_unknown_types(srv.callback)

    def declare(self, name, default, description, check=None, **kwargs):
        """Declare ``name`` and return its value; ParameterError if it is invalid."""
        if check is not None:
            self.checks[name] = check
        try:
            value = self.node.declare_parameter(
                name, default, descriptor(description, **kwargs)).value
        except (ParameterException, TypeError, ValueError) as error:
            raise ParameterError(f'invalid parameter {name!r}: {error}') from None
        self.values[name] = value
        return value

    def check_all(self):
        """Run every check on the declared values; ParameterError on the first failure."""
        for name, check in self.checks.items():
            reason = check(self.values[name], self.values)
            if reason:
                raise ParameterError(f'invalid parameter {name!r} ({self.values[name]!r}): '
                                     f'{reason}')

    def _set_atomically(self, parameters):
        unknown = [p.name for p in parameters if not self.node.has_parameter(p.name)]
        if unknown:
            known = ', '.join(sorted(self.node.list_parameters([], 0).names))
            return SetParametersResult(
                successful=False,
                reason=f'unknown parameter(s) {unknown} refused: known parameters: {known}')
        result = self._rclpy_set_atomically(parameters)
        names = [p.name for p in parameters]
        if not result.successful and not any(name in result.reason for name in names):
            result.reason = f'{", ".join(names)} refused: {result.reason}'
        return result

    def _validate(self, parameters):
        # Declaration sets parameters too; those are checked by check_all() instead.
        if any(p.name not in self.values for p in parameters):
            return SetParametersResult(successful=True)
        values = dict(self.values)
        values.update({p.name: p.value for p in parameters})
        for parameter in parameters:
            check = self.checks.get(parameter.name)
            reason = check(parameter.value, values) if check else None
            if reason:
                return SetParametersResult(
                    successful=False,
                    reason=f'{parameter.name} = {parameter.value!r} refused: {reason}')
        return SetParametersResult(successful=True)

    def _apply(self, parameters):
        # Runs after declarations too, before declare() has recorded the value: skip those.
        changed = {p.name: p.value for p in parameters if p.name in self.values}
        if not changed:
            return
        self.values.update(changed)
        if self.on_change is not None:
            self.on_change(set(changed))


_TYPE_CODES = frozenset(t.value for t in Parameter.Type)


def _refusing_unknown_types(callback):
    """Wrap a set_parameters(_atomically) service callback: unknown type codes are refused."""
    def guarded(request, response):
        bad = [p.name for p in request.parameters if p.value.type not in _TYPE_CODES]
        if not bad:
            return callback(request, response)
        refusal = SetParametersResult(
            successful=False, reason=f'parameter(s) {bad} refused: unknown ParameterValue type '
            f'code (known: {sorted(_TYPE_CODES)})')
        if not hasattr(response, 'results'):  # atomically: all or nothing
            response.result = refusal
            return response
        good = [p for p in request.parameters if p.value.type in _TYPE_CODES]
        answered = iter(callback(type(request)(parameters=good), type(response)()).results)
        response.results = [next(answered) if p.value.type in _TYPE_CODES else refusal
                            for p in request.parameters]
        return response
    return guarded


def refuse_unknown_overrides(nodes):
    """Raise ParameterError for a parameter given to a node (``-p``, params file) none declared.

    rclpy ignores an override that names no declared parameter, so a misspelled ``-p`` would
    go unnoticed. Call it once every node of the process has declared its parameters: the
    nodes of one process (a fleet host) share the command line's overrides, so a name
    counts as known when any of them declared it. rclpy keeps a node's overrides (the
    command line's and its ``parameter_overrides``) only in ``Node._parameter_overrides``.
    """
    known = set()
    for node in nodes:
        known.update(node.list_parameters([], 0).names)
    for node in nodes:
        unknown = sorted(set(node._parameter_overrides) - known)
        if unknown:
            raise ParameterError(
                f'unknown parameter(s) {unknown} for node {node.get_fully_qualified_name()}; '
                f'known parameters: {", ".join(sorted(known))}')


def positive(value, _values=None):
    """Check: a finite number > 0."""
    if not math.isfinite(value) or value <= 0:
        return 'must be a finite number > 0'
    return None


def one_of(*choices):
    """Check factory: the value is one of ``choices``."""
    def check(value, _values=None):
        return None if value in choices else f'must be one of {list(choices)}'
    return check


def point_or_empty(value, _values=None):
    """Check: unset, ``[]`` or ``[x, y]`` with finite numbers."""
    if value is None or len(value) == 0:
        return None
    if len(value) != 2 or not all(math.isfinite(v) for v in value):
        return 'must be [x, y] in metres (two finite numbers) or [] for none'
    return None


def cli_parameter(args, name):
    """Return the value of ``-p name:=value`` among the ROS arguments of ``args``, or None.

    The policy nodes need the vessel id before the node exists, to put the node in the
    vessel's namespace (unique node names, hence unique parameter services).
    """
    args = list(sys.argv if args is None else args)
    inside = False
    for index, arg in enumerate(args):
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg in ('-p', '--param') and index + 1 < len(args):
            key, _, value = args[index + 1].partition(':=')
            if key == name:
                return value.strip().strip('\'"')
    return None
