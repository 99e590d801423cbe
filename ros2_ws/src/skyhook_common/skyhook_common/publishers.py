"""A second publisher on a topic, told from the publication sequence numbers of its messages.

DDS numbers the messages of each writer 1, 2, 3, ... (rclpy's message info calls it
`publication_sequence_number`), and a reliable reader gets each writer's messages in
order: the numbers of one publisher only increase, by more than one where messages were
lost or the reader matched late. A restarted publisher (a controller killed and started
again, as `--controller-restarts` does) begins a new run at 1, and the old one never
sends again. Two live publishers interleave: successive messages continue two runs in
turn. Counting publishers in the graph cannot tell these apart, since a killed
publisher stays discovered until its DDS lease ends.

So each message continues the run it fits best: of the runs whose last number is below
its own, the one with the largest (of runs ending on the same number, the most recently
continued); a message that fits no run begins a new one. Split this way, messages of k
publishers that interleave make at most k runs. A message that continues a run other
than the one the message before it continued was sent while another publisher was
sending: that is a second publisher, seen at the first message of the one after the
other's. A new run alone (a restart) is not.

What the numbers cannot show: a publisher whose messages all came before the topic's
own publisher began (a flood before the start) is the same sequence as a publisher that
was replaced by a restarted one. A message lost exactly where a restarted publisher's
run passes the last number of its predecessor's makes a restart look like one
interleaving (reliable transport does not lose messages unless a history overflows).
Number 0 (a middleware that gives none) is ignored: then nothing is detected.
"""

from __future__ import annotations

#: runs remembered at most; beyond, the one continued least recently is forgotten
MAX_RUNS = 64


class PublisherRuns:
    """The runs of one topic's publication sequence numbers (module docstring).

    The common case costs the caller one comparison: a message whose number is
    `expected` continues the current run, and the caller only sets `expected` to the
    number + 1; any other number goes to `see`.
    """

    __slots__ = ('expected', 'second_publisher', 'interleavings', 'runs', '_lasts')

    def __init__(self):
        self.expected = -1                  # the number that continues the current run (-1: no run yet)
        self.second_publisher = False
        self.interleavings = 0              # messages that continued a run other than the current one
        self.runs = 0                       # runs begun: 1 + restarts (+ publishers that began after another)
        self._lasts: list[int] = []         # each run's last number, least recently continued first

    def offer(self, number: int) -> bool:
        """One message's number, the fast path included; True if it showed the second publisher first."""
        if number == self.expected:
            self.expected = number + 1
            return False
        return self.see(number)

    def see(self, number: int) -> bool:
        """A number that does not continue the current run; True if it showed the second publisher first."""
        if number <= 0:
            return False
        lasts = self._lasts
        if lasts:
            lasts[-1] = self.expected - 1   # the fast path moved only `expected`
        best, best_last = -1, 0
        for i, last in enumerate(lasts):    # later runs win ties: they were continued more recently
            if best_last <= last < number:
                best, best_last = i, last
        self.expected = number + 1
        if best < 0:
            self.runs += 1
            lasts.append(number)
            if len(lasts) > MAX_RUNS:
                del lasts[0]
            return False
        if best == len(lasts) - 1:
            lasts[-1] = number
            return False
        del lasts[best]
        lasts.append(number)
        self.interleavings += 1
        first = not self.second_publisher
        self.second_publisher = True
        return first
