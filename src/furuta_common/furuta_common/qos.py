"""QoS profiles of the project's topics, each chosen on purpose."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Subscribing to sensor state and motor command in a control loop. Reliable,
#: so that lockstep never loses the one message it waits for. A short
#: keep-last history: a control loop wants the newest sample, not a backlog.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)


#: Taking the newest sample only: the controller's state input, a plant's
#: command input in real time. Depth 1: after a stall (a process stopped, a
#: loaded machine) the queued samples are history, and answering them would
#: drive the motor for a pendulum that is no longer there. Reliable, so that a
#: lockstep graph (one sample in flight at a time) never loses the one it waits for.
NEWEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

#: /clock as rclpy's time source subscribes to it (best effort, depth 1 would
#: also do); published reliably so that recorders can take it too.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

#: Latched set-points (hold times, references): a late joiner must get the
#: value in force, so transient-local with the last value kept.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Publishing every stream that is recorded (state, command, status), and
#: subscribing to record or collect it. Reliable with a deep history on both
#: sides: a reliable writer only re-sends what its history still holds, so a
#: slow reader (a recorder writing to disk on a loaded machine) would lose
#: samples behind a short one while a lockstep graph runs faster than real time.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

#: Status and estimates: published for monitoring and the bag.
STATUS_QOS = RECORD_QOS

#: Watching a stream (a dashboard, a plot): best effort, the newest few. A
#: reliable writer keeps what a reliable reader has not acknowledged and
#: re-sends it; a slow watcher must never make the control loop's publishers
#: do that work, and a lost sample on a plot is nothing.
MONITOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
