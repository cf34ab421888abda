"""What a bag lacks: the messages each node published against those the bag holds, per topic.

Every node of the stack reports ``published <topic>`` in its ``<node>: connections``
diagnostic status, and once more as it shuts down, after its last message, with ``final``
true (:func:`ur5_smfc.nodes.diagnostics.final_report`). The recorder reports what DDS told
it was lost (``lost <topic>`` in ``bag_recorder: recording``). Set against the bag's own
message counts these say exactly what is missing; without a final report (a killed node)
the count is the last periodic one, a lower bound, and the figures say so.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ur5_smfc.bag.reader import BagReader, DiagnosticStatusSeries

__all__ = ["TopicCompleteness", "topic_completeness", "bag_completeness", "completeness_summary"]

_PUBLISHED = "published "
_LOST = "lost "
_BEST_EFFORT = "best_effort "
RECORDER_STATUS = "bag_recorder: recording"


@dataclass(frozen=True)
class TopicCompleteness:
    """One topic's account.

    Attributes:
        topic: the topic name.
        published: messages its publishers reported (the sum over nodes).
        recorded: messages of the topic in the bag.
        exact: every publisher's count is its final one (else ``published`` is a lower bound).
        publishers: the nodes that reported a count.
        lost_reported: messages the recorder was told by DDS it lost (its last report; 0 without one).
        best_effort: the recorder subscribed the topic best effort (as the standard clock
            QoS asks): what a busy machine drops there is the QoS's, so it does not make the
            bag incomplete (its figures still say how many are missing).
    """

    topic: str
    published: int
    recorded: int
    exact: bool
    publishers: tuple[str, ...]
    lost_reported: int = 0
    best_effort: bool = False

    @property
    def missing(self) -> int:
        """Messages published but not in the bag (a lower bound unless ``exact``; negative
        when the bag holds more than was reported, e.g. from a publisher outside the stack)."""
        return self.published - self.recorded

    @property
    def fraction(self) -> float:
        """Recorded / published (1.0 when nothing was published)."""
        return self.recorded / self.published if self.published else 1.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready figures (``summary.json``'s ``bag_completeness``)."""
        return {
            "published": self.published, "recorded": self.recorded, "missing": self.missing,
            "fraction": self.fraction, "exact": self.exact, "publishers": list(self.publishers),
            "lost_reported": self.lost_reported, "best_effort": self.best_effort,
        }


def _last_values(series: DiagnosticStatusSeries) -> dict[str, str]:
    return dict(series.values[-1]) if series.values else {}


def topic_completeness(
    recorded: Mapping[str, int], diagnostics: Mapping[str, DiagnosticStatusSeries]
) -> dict[str, TopicCompleteness]:
    """Each counted topic's account from a bag's message counts and its diagnostics.

    Args:
        recorded: topic -> messages in the bag.
        diagnostics: status name -> series, as :meth:`BagReader.diagnostics` returns them.

    Returns:
        topic -> :class:`TopicCompleteness`, for every topic some node reported a count of,
        sorted by name.
    """
    counts: dict[str, list[tuple[str, int, bool]]] = {}
    for name, series in diagnostics.items():
        if not name.endswith(": connections"):
            continue
        node = name.split(":")[0]
        # the final report if there is one, else the last periodic report (a killed node)
        finals = [i for i, pairs in enumerate(series.values) if ("final", "true") in pairs]
        values = dict(series.values[finals[-1]]) if finals else _last_values(series)
        for key, value in values.items():
            if key.startswith(_PUBLISHED) and value.isdigit():
                counts.setdefault(key[len(_PUBLISHED):], []).append((node, int(value), bool(finals)))
    lost: dict[str, int] = {}
    best_effort: set[str] = set()
    if RECORDER_STATUS in diagnostics:
        for key, value in _last_values(diagnostics[RECORDER_STATUS]).items():
            if key.startswith(_LOST) and value.isdigit():
                lost[key[len(_LOST):]] = int(value)
            elif key.startswith(_BEST_EFFORT) and value == "true":
                best_effort.add(key[len(_BEST_EFFORT):])
    return {
        topic: TopicCompleteness(
            topic=topic,
            published=sum(n for _, n, _ in reports),
            recorded=int(recorded.get(topic, 0)),
            exact=all(final for _, _, final in reports),
            publishers=tuple(node for node, _, _ in reports),
            lost_reported=lost.get(topic, 0),
            best_effort=topic in best_effort,
        )
        for topic, reports in sorted(counts.items())
    }


def bag_completeness(path: str | Path, *, recover: bool = False) -> dict[str, TopicCompleteness]:
    """:func:`topic_completeness` of the bag at ``path`` (read through recovery if ``recover``
    and the bag is damaged).

    Raises:
        BagReadError: the bag cannot be read.
    """
    with BagReader(path, recover=recover) as bag:
        topics = bag.topics()
        diagnostics = bag.diagnostics() if topics.get("/diagnostics") and topics["/diagnostics"].count else {}
        return topic_completeness({t: info.count for t, info in topics.items()}, diagnostics)


def completeness_summary(accounts: Mapping[str, TopicCompleteness]) -> dict[str, Any]:
    """``{"complete": bool, "exact": bool, "topics": {topic: figures}}``: complete when no
    topic the recorder subscribed reliably misses a message, exact when every count is a
    final one."""
    return {
        "complete": all(a.missing <= 0 for a in accounts.values() if not a.best_effort),
        "exact": all(a.exact for a in accounts.values()),
        "topics": {t: a.as_dict() for t, a in accounts.items()},
    }
