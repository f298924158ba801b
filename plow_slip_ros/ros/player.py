# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""Replay a rosbag2 MCAP bag over DDS: each message on its recorded topic and type.

The ROS 2 adapter of :class:`~plow_slip_ros.formats.bag.BagReader` (``ros2 bag play`` is not
available as a wheel). Messages go out in log-time order, as the stored CDR bytes
(``Publisher.publish`` accepts ``bytes``), on reliable publishers of depth 10. The pacing
follows the log time::

    t_wall(m) = t_wall(start) + (t_log(m) - t_log(first)) / rate

With ``clock=True`` a ``rosgraph_msgs/msg/Clock`` carrying the log time is published on
``/clock`` before the first message of each new log time, so a node with ``use_sim_time``
follows the bag. With ``loop=True`` the bag starts again at its end (the clock jumps back).
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from plow_slip_ros.formats.bag import BagReader
from plow_slip_ros.errors import InputError
from plow_slip_ros.ros.convert import message_class

#: QoS depth of every replay publisher (reliable, volatile, keep last).
QOS_DEPTH = 10
#: Topic of the simulated clock.
CLOCK_TOPIC = '/clock'
#: Longest single sleep [s], so that a shutdown is noticed quickly.
_MAX_SLEEP = 0.05


@dataclass(frozen=True)
class PlayResult:
    """What :meth:`BagPlayer.play` did.

    Attributes:
        published: Messages published per topic.
        clock_messages: ``/clock`` messages published.
        passes: Complete passes through the bag.
        stopped: True when the play stopped early (shutdown or ``should_stop``).
        first_log_time_ns: Log time of the first message played [ns] (None: nothing played).
        last_log_time_ns: Log time of the last message played [ns] (None: nothing played).
    """

    published: Mapping[str, int]
    clock_messages: int
    passes: int
    stopped: bool
    first_log_time_ns: int | None
    last_log_time_ns: int | None

    @property
    def total(self) -> int:
        """Messages published over all topics (``/clock`` not counted)."""
        return sum(self.published.values())


#: The rclpy message class of a type name (:func:`plow_slip_ros.ros.convert.message_class`).
import_message_type = message_class


class BagPlayer:
    """Publishes the messages of one bag from an rclpy node.

    The publishers are created in the constructor (one per played topic, plus ``/clock``),
    so that a caller can wait for subscribers before :meth:`play`. Topics whose types are
    not importable are skipped; they are listed in :attr:`skipped`.

    Args:
        node: The rclpy node that owns the publishers.
        bag: A :class:`BagReader` or a bag path (rosbag2 folder or ``.mcap``).
        rate: Speed factor of the pacing (> 0); 0 plays as fast as possible.
        clock: Also publish ``/clock`` with the log time.
        topics: Topics to play (default: all). Unknown topics are an :class:`InputError`.
        loop: Start again at the end of the bag until stopped.
        sleep: Sleep function [s] (tests may replace it).

    Raises:
        BagError: The bag cannot be read.
        InputError: Negative or non-finite rate, a topic that is not in the bag, or no
            playable topic left.
    """

    def __init__(self, node: Any, bag: BagReader | str | os.PathLike[str], *,
                 rate: float = 1.0, clock: bool = False, topics: Iterable[str] | None = None,
                 loop: bool = False, sleep: Callable[[float], None] = time.sleep) -> None:
        """Open the bag, check the options and create the publishers."""
        from rclpy.qos import (
            DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
        if not (isinstance(rate, (int, float)) and rate >= 0.0 and rate != float('inf')):
            raise InputError(f'rate must be >= 0 (0: as fast as possible), got {rate!r}')
        self.reader = bag if isinstance(bag, BagReader) else BagReader(bag)
        self.node = node
        self.rate = float(rate)
        self.loop = bool(loop)
        self._sleep = sleep
        bag_topics = self.reader.info.topics
        wanted = list(bag_topics) if topics is None else list(dict.fromkeys(topics))
        missing = [t for t in wanted if t not in bag_topics]
        if missing:
            raise InputError(f"topic {', '.join(missing)} not in the bag (it has "
                             f"{', '.join(sorted(bag_topics))})")
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.publishers: dict[str, Any] = {}
        skipped: dict[str, str] = {}
        for topic in wanted:
            msgtype = bag_topics[topic]
            try:
                cls = import_message_type(msgtype)
            except InputError:
                skipped[topic] = msgtype
                continue
            self.publishers[topic] = node.create_publisher(cls, topic, qos)
        #: Topics not played because their types are not importable: {topic: type}.
        self.skipped: Mapping[str, str] = MappingProxyType(skipped)
        if not self.publishers:
            raise InputError('no playable topic (types not importable: '
                             f"{', '.join(sorted(set(skipped.values()))) or 'none'})")
        self.clock_publisher = None
        self._clock_type = None
        if clock:
            from rosgraph_msgs.msg import Clock
            self._clock_type = Clock
            self.clock_publisher = node.create_publisher(Clock, CLOCK_TOPIC, qos)

    def wait_for_subscribers(self, timeout: float, *,
                             spin: Callable[[float], None] | None = None) -> bool:
        """Wait until every played topic has at least one subscriber, at most ``timeout`` [s].

        Args:
            timeout: Longest wait [s] (wall clock).
            spin: Called with a period [s] while waiting (default: sleep).

        Returns:
            True when every topic has a subscriber.
        """
        end = time.monotonic() + timeout
        while True:
            if all(p.get_subscription_count() > 0 for p in self.publishers.values()):
                return True
            if time.monotonic() >= end or not self._ok():
                return False
            (spin or self._sleep)(0.02)

    def _ok(self) -> bool:
        return bool(self.node.context.ok())

    def _wait_until(self, deadline: float, stop: Callable[[], bool]) -> bool:
        """Sleep until the monotonic ``deadline``; False when stopped meanwhile."""
        while True:
            if stop():
                return False
            left = deadline - time.monotonic()
            if left <= 0.0:
                return True
            self._sleep(min(left, _MAX_SLEEP))

    def play(self, *, should_stop: Callable[[], bool] | None = None) -> PlayResult:
        """Publish the bag (all of it, or until stopped when looping).

        Args:
            should_stop: Polled between messages; True stops the play.

        Returns:
            What was published.
        """
        from rclpy.time import Time

        def stop() -> bool:
            return not self._ok() or (should_stop is not None and should_stop())

        counts = {t: 0 for t in self.publishers}
        clock_count = passes = 0
        first = last = None
        stopped = False
        topics = list(self.publishers)
        while not stopped:
            start_wall = time.monotonic()
            start_log = None
            last_clock = None
            played_any = False
            for msg in self.reader.raw_messages(topics):
                if start_log is None:
                    start_log = msg.log_time_ns
                if self.rate > 0.0:
                    due = start_wall + (msg.log_time_ns - start_log) * 1e-9 / self.rate
                    if not self._wait_until(due, stop):
                        stopped = True
                        break
                elif stop():
                    stopped = True
                    break
                try:
                    if self.clock_publisher is not None and msg.log_time_ns != last_clock:
                        self.clock_publisher.publish(self._clock_type(
                            clock=Time(nanoseconds=msg.log_time_ns).to_msg()))
                        last_clock = msg.log_time_ns
                        clock_count += 1
                    self.publishers[msg.topic].publish(bytes(msg.data))
                except Exception:
                    if self._ok():
                        raise
                    stopped = True              # shut down (SIGINT) while publishing
                    break
                counts[msg.topic] += 1
                played_any = True
                first = msg.log_time_ns if first is None else first
                last = msg.log_time_ns
            else:
                passes += 1
            if not self.loop or not played_any:
                break
        return PlayResult(published=MappingProxyType(counts), clock_messages=clock_count,
                          passes=passes, stopped=stopped, first_log_time_ns=first,
                          last_log_time_ns=last)

    def destroy(self) -> None:
        """Destroy the publishers (the node stays)."""
        for pub in [*self.publishers.values(), self.clock_publisher]:
            if pub is not None:
                self.node.destroy_publisher(pub)
        self.publishers = {}
        self.clock_publisher = None


def play_bag(reader: BagReader, *, label: str, rate: float, clock: bool,
             topics: Any = None, loop: bool = False, wait_for_subscribers: float = 0.0,
             report: Callable[..., None] = print) -> PlayResult | None:
    """Play ``reader`` over DDS inside rclpy.init / try / finally (``plow-slip play``).

    ``report(line, warning=False)`` receives the progress lines. KeyboardInterrupt and an
    external shutdown end the play cleanly (None is returned then).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    rclpy.init(args=None)
    node = player = None
    result = None
    try:
        node = rclpy.create_node('plow_slip_player')
        player = BagPlayer(node, reader, rate=rate, clock=clock, topics=topics, loop=loop)
        if player.skipped:
            report('plow-slip play: skipping topics with types not importable in rclpy: '
                   + ', '.join(f'{t} ({m})' for t, m in player.skipped.items()), warning=True)
        if wait_for_subscribers > 0.0:
            player.wait_for_subscribers(wait_for_subscribers)
        report(f'playing {label}: {len(player.publishers)} topics'
               + (' and /clock' if clock else '')
               + (f' at rate {rate:g}' if rate > 0 else ' as fast as possible')
               + (' in a loop' if loop else ''))
        result = player.play()
        report(f'published {result.total} messages'
               + (f' and {result.clock_messages} /clock' if clock else '')
               + f' in {result.passes} pass(es)' + (' (stopped)' if result.stopped else ''))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if player is not None:
            try:
                player.destroy()
            except Exception:  # noqa: BLE001 - the context may be shut down already
                pass
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return result
