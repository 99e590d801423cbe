"""The second-publisher rule: interleaved runs of sequence numbers are a second publisher, a restart is not."""

import itertools
import random

import pytest

from skyhook_common.publishers import MAX_RUNS, PublisherRuns


def feed(numbers):
    """(runs, index of the message that showed the second publisher or None) after `numbers`."""
    runs = PublisherRuns()
    shown = [i for i, number in enumerate(numbers) if runs.offer(number)]
    assert len(shown) <= 1, 'shown once'
    return runs, (shown[0] if shown else None)


def merges(*lengths):
    """Every order in which publishers of these run lengths (each numbering 1, 2, ...) can deliver."""
    def orders(left):
        if not any(left):
            yield ()
        for p, n in enumerate(left):
            if n:
                for rest in orders(left[:p] + (n - 1,) + left[p + 1:]):
                    yield (p, *rest)
    for order in orders(tuple(lengths)):
        counters = [0] * len(lengths)
        numbers = []
        for p in order:
            counters[p] += 1
            numbers.append(counters[p])
        yield order, numbers


def restart_shaped(numbers) -> bool:
    """The numbers are also those of one publisher, restarted: consecutive runs, each after the first from 1."""
    return all(b == a + 1 or b == 1 for a, b in zip(numbers, numbers[1:]))


def test_one_publisher_is_one_run():
    runs, shown = feed(range(1, 10_001))
    assert (shown, runs.runs, runs.interleavings, runs.second_publisher) == (None, 1, 0, False)


def test_one_publisher_with_losses_or_matched_late_is_one_run():
    rng = random.Random(1)
    numbers = sorted(rng.sample(range(500, 100_000), 5_000))
    runs, shown = feed(numbers)
    assert (shown, runs.runs) == (None, 1)


@pytest.mark.parametrize('old, new', [(100, 40), (100, 100), (100, 101), (100, 5_000), (1, 1), (1, 7), (7, 1)])
def test_a_restarted_publisher_is_a_new_run_not_a_second_publisher(old, new):
    runs, shown = feed([*range(1, old + 1), *range(1, new + 1)])
    assert (shown, runs.runs, runs.second_publisher) == (None, 2, False)


def test_restarts_one_after_another_of_any_lengths_are_never_a_second_publisher():
    for lengths in itertools.product((1, 2, 3, 5, 8), repeat=3):
        numbers = [n for length in lengths for n in range(1, length + 1)]
        runs, shown = feed(numbers)
        assert shown is None and runs.runs == 3, lengths
    runs, shown = feed([n for length in [30, 2, 50, 1, 49, 70] for n in range(1, length + 1)])
    assert shown is None and runs.runs == 6


def test_a_restart_after_a_reader_matched_late_is_a_new_run():
    runs, shown = feed([*range(700, 900), *range(1, 1_000)])
    assert (shown, runs.runs) == (None, 2)


@pytest.mark.parametrize('at', [2, 50, 499])
def test_one_stray_message_mid_run_is_shown_at_the_next_message_of_the_stream(at):
    """(After the stream's first message only, it would be a restart: 1, 1, 2, ...)"""
    numbers = [*range(1, at + 1), 1, *range(at + 1, 1_000)]
    runs, shown = feed(numbers)
    assert shown == at + 1 and runs.second_publisher and runs.interleavings == 1


def test_a_few_stray_messages_mid_run_are_a_second_publisher():
    runs, shown = feed([*range(1, 300), 1, 2, 3, *range(300, 400), 4, *range(400, 500)])
    assert shown == 302 and runs.interleavings == 3 and runs.runs == 2


def test_two_live_publishers_interleave_and_are_shown_at_once():
    for offset in (0, 1, 5, 1_000):
        a, b = list(range(offset + 1, offset + 2_001)), list(range(1, 2_001))
        numbers = [n for pair in zip(a, b) for n in pair]
        runs, shown = feed(numbers)
        assert shown is not None and shown <= 3, offset
        assert runs.runs == 2 and runs.interleavings > 1_000


def test_two_publishers_at_random_rates_are_shown_unless_a_restart_gives_the_same_numbers():
    rng = random.Random(7)
    for _ in range(2_000):
        counters = [0, 0]
        share = rng.choice((0.02, 0.5, 0.98))
        numbers = []
        for _ in range(rng.randrange(2, 300)):
            p = 0 if rng.random() < share else 1
            counters[p] += 1
            numbers.append(counters[p])
        runs, shown = feed(numbers)
        assert (shown is not None) == (not restart_shaped(numbers)), numbers


def test_two_publishers_starting_together_with_equal_numbers_are_a_second_publisher():
    runs, shown = feed([1, 1, 2, 2, 3, 3])
    assert shown == 3


@pytest.mark.parametrize('lengths', [(a, b) for a in range(1, 7) for b in range(1, 7)] + [(2, 2, 2), (3, 2, 1),
                                                                                          (1, 3, 3), (2, 3, 2)])
def test_every_delivery_order_is_shown_unless_a_restart_gives_the_same_numbers(lengths):
    """Exhaustive over the orders of two or three publishers: the rule shows a second
    publisher exactly when the numbers are not also those of one restarted publisher."""
    for order, numbers in merges(*lengths):
        runs, shown = feed(numbers)
        assert (shown is not None) == (not restart_shaped(numbers)), (order, numbers)


def test_a_restart_followed_by_a_stray_is_a_second_publisher():
    numbers = [*range(1, 500), *range(1, 200), 1, *range(200, 300)]
    runs, shown = feed(numbers)
    assert shown == 499 + 199 + 1 and runs.runs == 3


def test_a_stray_followed_by_a_restart_is_a_second_publisher():
    runs, shown = feed([*range(1, 500), 1, *range(500, 600), *range(1, 100)])
    assert shown == 500 and runs.runs == 3


def test_a_second_publisher_whose_messages_all_came_first_looks_like_a_restart():
    """The limit of what the numbers show (module docstring): a flood before the stream began."""
    runs, shown = feed([*range(1, 4_001), *range(1, 3_001)])
    assert shown is None and runs.runs == 2
    runs, shown = feed([*range(1, 4_001), *range(1, 10_001)])
    assert shown is None
    runs, shown = feed([*range(1, 300), *range(1, 300), 300])   # a stray of as many messages as the stream's
    assert shown is None


def test_a_loss_where_a_restarted_run_passes_its_predecessor_looks_like_an_interleaving():
    """The other limit: the new run lost the messages at which it passed the old one's last number."""
    runs, shown = feed([*range(1, 101), *range(1, 100), *range(101, 200)])
    assert shown is not None
    runs, shown = feed([*range(1, 101), *range(1, 99), *range(100, 200)])     # a loss before it: no
    assert shown is None


def test_no_numbers_detect_nothing():
    runs, shown = feed([0] * 1_000)
    assert (shown, runs.runs) == (None, 0)
    runs, shown = feed([1, 2, 0, 3, 0, 1, 4])     # 0 is skipped: the 1 and the 4 still interleave
    assert shown == 6


def test_the_fast_path_and_see_alone_agree():
    rng = random.Random(3)
    for _ in range(300):
        numbers = [rng.randrange(0, 30) for _ in range(rng.randrange(1, 60))]
        fast, slow = PublisherRuns(), PublisherRuns()
        shown_fast = [fast.offer(n) for n in numbers]
        shown_slow = [slow.see(n) for n in numbers]
        assert shown_fast == shown_slow, numbers
        assert (fast.runs, fast.interleavings) == (slow.runs, slow.interleavings)


def test_runs_are_bounded():
    runs = PublisherRuns()
    for restart in range(3 * MAX_RUNS):
        for n in range(1, 3 * MAX_RUNS + 1 - restart):
            runs.offer(n)
    assert runs.runs == 3 * MAX_RUNS and not runs.second_publisher
    assert len(runs._lasts) <= MAX_RUNS
