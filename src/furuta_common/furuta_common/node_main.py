"""The one ``main()`` shape of every node (init, spin, clean shutdown)."""
from __future__ import annotations

import sys
from typing import Callable, Optional, Sequence

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from .params import ParamError


def run_node(factory: Callable[[], Node], args: Optional[Sequence[str]] = None) -> int:
    """Create the node from ``factory`` and spin it until SIGINT, SIGTERM or shutdown.

    Start-up errors in the parameters end the process with a one-line reason
    on stderr and exit code 2. The node is destroyed and the context shut
    down on every path.
    """
    rclpy.init(args=args)
    node: Optional[Node] = None
    code = 0
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParamError, InvalidParameterValueException, InvalidParameterTypeException) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
