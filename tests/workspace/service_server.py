"""
Serve every usv_formation_msgs service with the sample responses of workspace_samples.

Run as a separate process by test_workspace_interfaces.py: each service is offered at
/test/<Name>; every request received is printed to stdout as one JSON line
{"service": ..., "request": {...}} and answered with SERVICES[type][1].
"""

import json
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from usv_tools.message_json import message_to_dict
from workspace_samples import fill
from workspace_samples import interface_class
from workspace_samples import SERVICES


class SampleServer(Node):
    """Answer every usv_formation_msgs service with its sample response."""

    def __init__(self):
        super().__init__('sample_service_server')
        self.sample_services = []
        for type_name, (_, response_values) in SERVICES.items():
            srv_type = interface_class(type_name)
            name = '/test/' + type_name.rsplit('/', 1)[1]
            self.sample_services.append(self.create_service(
                srv_type, name, self._handler(type_name, response_values)))
        print('ready', flush=True)

    def _handler(self, type_name, response_values):
        def handle(request, response):
            print(json.dumps({'service': type_name, 'request': message_to_dict(request)}),
                  flush=True)
            return fill(response, response_values)
        return handle


def main():
    rclpy.init()
    node = None
    try:
        node = SampleServer()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
