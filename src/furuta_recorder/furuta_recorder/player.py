"""Publishing recorded messages on the graph with their original timing."""
from __future__ import annotations

import time

from furuta_common.graph import GraphClient
from furuta_common.msgs import message_class
from furuta_common.qos import RECORD_QOS


class PlayError(ValueError):
    """The messages cannot be published (a type this install lacks); one-line reason."""


def message_classes(types: dict[str, str]) -> dict[str, type]:
    """Topic -> message class; :class:`PlayError` naming every topic whose type is unknown."""
    classes, missing = {}, []
    for topic, msgtype in types.items():
        try:
            classes[topic] = message_class(msgtype)
        except (ImportError, AttributeError, ValueError):
            missing.append(f"{topic} ({msgtype})")
    if missing:
        raise PlayError(f"message types not installed here: {', '.join(missing)}; "
                        "leave those topics out with --topics")
    return classes


def play(rows: list[tuple[str, str, int, bytes]], types: dict[str, str], *,
         rate: float = 1.0, wait_for_subscribers_s: float = 5.0) -> dict[str, int]:
    """Publish ``rows`` (topic, type, time ns, CDR) at their recorded spacing / ``rate``.

    Before the first message it waits up to ``wait_for_subscribers_s`` for
    every topic to have a subscriber (discovery takes a moment), so that a
    tool started before the player gets the whole replay. Raises
    :class:`PlayError` if a topic's message type is not installed.
    """
    counts = {t: 0 for t in types}
    classes = message_classes(types)      # before any node: a missing type is one line
    with GraphClient("furuta_bag_player") as client:
        pubs = {t: client.publisher(classes[t], t, RECORD_QOS) for t in types}
        deadline = time.monotonic() + wait_for_subscribers_s
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() > 0 for p in pubs.values()):
            client.spin_for(0.05)
        client.spin_for(0.2)     # matched: let the reliable handshake settle
        start_wall = time.monotonic()
        start_bag = rows[0][2]
        for topic, _, stamp, data in rows:
            due = start_wall + (stamp - start_bag) * 1e-9 / rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pubs[topic].publish(data)
            counts[topic] += 1
        client.spin_for(0.5)
    return counts
