"""The one ``main()`` shape of every node (init, spin, clean shutdown)."""
from __future__ import annotations

import sys
from typing import Callable, Optional, Sequence

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import uninstall_signal_handlers

from .loop_timing import LoopTiming
from .params import ParamError
from .realtime import take_priority


def loop_priority(node: Node, priority: int, *, applies: bool = True) -> None:
    """Take the real-time ``priority`` for ``node``'s process (see furuta_common.realtime),
    saying so in the log; a refusal is a warning, not an error. ``applies=False`` (a
    lockstep run) leaves the scheduler alone."""
    if not applies or priority <= 0:
        return
    refused = take_priority(priority)
    if refused:
        node.get_logger().warning(refused)
    else:
        node.get_logger().info(f"SCHED_FIFO priority {priority}")


def save_timing(node: Node, timing: Optional[LoopTiming], path: str) -> None:
    """Write ``timing`` to ``path`` when a node stops (nothing if either is unset); a
    failure is logged, never raised: the node's shutdown goes on."""
    if timing is None or not path:
        return
    try:
        node.get_logger().info(f"loop timing written to {timing.save(path)}")
    except OSError as exc:
        node.get_logger().error(f"loop timing not written: {exc}")


def run_node(factory: Callable[[], Node], args: Optional[Sequence[str]] = None) -> int:
    """Create the node from ``factory`` and spin it until SIGINT, SIGTERM or shutdown.

    Start-up errors in the parameters end the process with a one-line reason
    on stderr and exit code 2. An error raised once the context has been shut
    down (a signal racing the executor) counts as the clean stop it is. The
    node is destroyed, the context shut down and rclpy's signal handlers
    uninstalled on every path.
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
    except Exception:
        # rclpy's SIGINT/SIGTERM handler shuts the context down from another
        # thread; if that lands between the executor's check and its wait set,
        # spin raises RCLError ("context is not valid") instead of
        # ExternalShutdownException. After a shutdown that is the signal's
        # clean stop; with the context still valid it is a real fault.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        # try_shutdown leaves rclpy's SIGINT/SIGTERM handlers installed; a
        # process that goes on (a test, an in-process run) gets its own back.
        uninstall_signal_handlers()
    return code
