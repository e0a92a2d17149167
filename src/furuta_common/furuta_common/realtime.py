"""A real-time loop's process first on the CPU: SCHED_FIFO for the nodes that close it.

On a machine that also runs a browser, a recorder or a build, a node of the
loop woken by its timer or by a message waits behind whatever holds the
CPU; under the normal scheduler that wait is the loop's largest and least
predictable cost (measured: docs/live.md, bench/RESULTS.md). A SCHED_FIFO
thread runs as soon as it is woken. The ROS 2 real-time demo
(``pendulum_control``) does the same.

The priority is below 50 by default: on a PREEMPT_RT kernel the interrupt
threads sit at 50, and the rig's serial or network interrupt, which carries
the samples, must still go first. ``SCHED_RESET_ON_FORK`` keeps it from
the processes and threads a node starts later (the controller's LQR design
worker must not run at the loop's priority). The kernel's real-time
throttling (95 % of each CPU by default) still leaves the machine its
share if a node ever spun.
"""
from __future__ import annotations

import os
from typing import Optional

from .params import ParamSpec

#: The default SCHED_FIFO priority of the loop's nodes (see the module docstring).
LOOP_PRIORITY = 40


def priority_spec(default: int = LOOP_PRIORITY) -> ParamSpec:
    """The ``realtime_priority`` row of a loop node's table (one definition for all)."""
    return ParamSpec("realtime_priority", default,
                     "SCHED_FIFO priority every thread of the node's process takes at start, "
                     "so that other programs cannot delay the loop (0: the normal scheduler). "
                     "Needs CAP_SYS_NICE (root, or an rtprio limit); refused: a warning and "
                     "the normal scheduler. Real time only: lockstep runs ignore it",
                     "", 0, 98, read_only=True)


def take_priority(priority: int) -> Optional[str]:
    """Put every thread of this process under SCHED_FIFO at ``priority`` (1-98).

    Returns
    -------
    str or None
        None when done (or ``priority`` is 0); otherwise why not, in one line
        (the process keeps the normal scheduler).
    """
    if priority <= 0:
        return None
    if not hasattr(os, "sched_setscheduler"):
        return "this system has no SCHED_FIFO (os.sched_setscheduler)"
    policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
    param = os.sched_param(priority)
    try:
        threads = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        threads = [0]
    try:
        for tid in threads:
            try:
                os.sched_setscheduler(tid, policy, param)
            except ProcessLookupError:
                continue                    # a thread that ended meanwhile
    except PermissionError:
        return (f"SCHED_FIFO priority {priority} refused (no CAP_SYS_NICE or rtprio limit): "
                "the normal scheduler")
    except OSError as exc:
        return f"SCHED_FIFO priority {priority} refused ({exc}): the normal scheduler"
    return None
