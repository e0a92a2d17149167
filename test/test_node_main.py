"""run_node: the one main() of every node, on its clean and faulty paths (in process)."""
import os
import signal

import pytest
import rclpy
from rclpy.node import Node

from furuta_common.node_main import run_node


def _node_whose_timer(action):
    """A factory for a node that runs ``action`` once from a 10 ms timer."""
    def factory() -> Node:
        node = Node("run_node_probe")
        node.create_timer(0.01, action)
        return node
    return factory


def test_an_error_after_a_signals_shutdown_is_a_clean_stop():
    """The race seen in CI: the signal handler shuts the context down and spin then
    fails to build its wait set. That is SIGTERM doing its job: exit code 0."""
    def shut_down_then_fail():
        rclpy.shutdown()
        raise RuntimeError("failed to initialize wait set: the given context is not valid")

    assert run_node(_node_whose_timer(shut_down_then_fail), args=[]) == 0
    assert not rclpy.ok()


def test_an_error_with_the_context_still_valid_is_raised():
    def fail():
        raise RuntimeError("a real fault in a callback")

    with pytest.raises(RuntimeError, match="real fault"):
        run_node(_node_whose_timer(fail), args=[])
    assert not rclpy.ok(), "the context is shut down on the error path too"


def test_the_process_gets_its_signal_handlers_back():
    """rclpy installs SIGINT/SIGTERM handlers at init; after run_node a process that goes
    on (this test process) must see SIGINT as KeyboardInterrupt again (found in CI: the
    runner's shield test after these tests did not)."""
    def fail():
        raise RuntimeError("a fault, on the path that does not call rclpy.shutdown")

    with pytest.raises(RuntimeError):
        run_node(_node_whose_timer(fail), args=[])
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
