"""QoS profiles of the project's topics, each chosen on purpose."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Sensor state and motor command. Reliable, so that lockstep never loses the
#: one message it waits for and the recorder gets every sample; a reliable
#: publisher still serves best-effort subscribers. A short keep-last history:
#: a control loop wants the newest sample, never a backlog.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

#: Status and estimates: for monitoring and the bag, same reasoning.
STATUS_QOS = CONTROL_QOS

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

#: Recording and collecting: reliable with a deep history, so that a slow
#: reader (a recorder writing to disk, a scenario player) loses nothing while
#: a lockstep graph runs faster than real time.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
