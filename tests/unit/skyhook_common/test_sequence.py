"""The grid-sequence admission rule: a stray stamp never pushes the stream's own messages out."""

import pytest

from skyhook_common.sequence import NOT_INCREASING, OFF_GRID, OUT_OF_SEQUENCE, TOO_FAR_AHEAD, GridSequence

H = 1_000_000


def feed(sequence, messages):
    """Offer (stamp, payload) pairs; (admitted, rejected) over all of them."""
    admitted, rejected = [], []
    for stamp, payload in messages:
        result = sequence.offer(stamp, payload)
        admitted += result.admitted
        rejected += result.rejected
    return admitted, rejected


def stream(n, start=0, tag='real'):
    return [(k * H, (tag, k)) for k in range(start, n)]


@pytest.mark.parametrize('period_ns', [H, None], ids=['given', 'learned'])
def test_a_clean_stream_is_admitted_as_it_comes(period_ns):
    admitted, rejected = feed(GridSequence(period_ns), stream(50))
    assert admitted == stream(50) and rejected == []


@pytest.mark.parametrize('ahead', [1, 2, 40, 2000], ids=lambda a: f'{a}-periods-ahead')
def test_one_message_stamped_ahead_is_rejected_and_the_stream_goes_on(ahead):
    messages = stream(10) + [((10 + ahead) * H, ('stray', 0))] + stream(3000, start=10)
    admitted, rejected = feed(GridSequence(H), messages)
    assert admitted == stream(3000), 'every genuine message, in order, and nothing else'
    assert rejected == [((10 + ahead) * H, ('stray', 0), OUT_OF_SEQUENCE)]


def test_a_stray_beyond_the_end_stays_held_and_is_dropped():
    sequence = GridSequence(H)
    admitted, rejected = feed(sequence, stream(5) + [(10**12, ('stray', 0))] + stream(20, start=5))
    assert admitted == stream(20) and rejected == [] and sequence.held == 1
    assert sequence.drop_held() == [(10**12, ('stray', 0))] and sequence.held == 0


def test_off_grid_and_not_increasing_are_rejected_at_once():
    sequence = GridSequence(H)
    admitted, rejected = feed(sequence, stream(5) + [(4 * H + H // 2, 'x'), (2 * H, 'y')] + stream(8, start=5))
    assert admitted == stream(8)
    assert [reason for _, _, reason in rejected] == [OFF_GRID, NOT_INCREASING]


def test_a_lost_message_costs_one_message_of_delay_not_data():
    """A gap in the stream: the message after it is held until the next one passes it."""
    messages = [m for m in stream(20) if m[0] != 7 * H]
    sequence = GridSequence(H)
    result = [sequence.offer(*m) for m in messages]
    assert result[7].admitted == []                          # 8 held: 7 may still come
    assert result[8].admitted == [(8 * H, ('real', 8)), (9 * H, ('real', 9))]
    admitted = [m for r in result for m in r.admitted]
    assert admitted == messages and sequence.held == 0


def test_the_same_message_again_is_a_repeat_a_changed_one_is_rejected():
    sequence = GridSequence(H)
    feed(sequence, stream(3))
    assert sequence.offer(2 * H, ('real', 2)).repeated
    again = sequence.offer(2 * H, ('other', 2))
    assert not again.repeated and again.rejected == [(2 * H, ('other', 2), NOT_INCREASING)]


def test_a_learned_grid_keeps_its_origin_and_spacing():
    sequence = GridSequence()
    admitted, rejected = feed(sequence, [(5 * H, 'a'), (7 * H, 'b'), (8 * H, 'c'), (9 * H, 'd'), (11 * H, 'e')])
    assert sequence.period_ns == 2 * H
    assert admitted == [(5 * H, 'a'), (7 * H, 'b'), (9 * H, 'd'), (11 * H, 'e')]
    assert [(s, r) for s, _, r in rejected] == [(8 * H, OFF_GRID)]


def test_held_messages_are_bounded():
    sequence = GridSequence(H, max_held=3)
    # later strays stamped before the held ones do not pass them: each is held as well
    admitted, rejected = feed(sequence, stream(2) + [(k * H, 'ahead') for k in (13, 12, 11, 10)])
    assert admitted == stream(2) and sequence.held == 3
    assert rejected == [(10 * H, 'ahead', TOO_FAR_AHEAD)]


def test_reset_starts_a_new_run():
    sequence = GridSequence(H)
    feed(sequence, stream(10) + [(50 * H, 'held')])
    sequence.reset()
    admitted, rejected = feed(sequence, stream(3))
    assert admitted == stream(3) and rejected == [] and sequence.held == 0


def test_release_next_admits_the_earliest_held_and_what_follows_it():
    sequence = GridSequence(H)
    feed(sequence, stream(5) + [(12 * H, 'c'), (8 * H, 'b'), (7 * H, 'a')])   # none passes another
    assert sequence.held == 3
    assert sequence.release_next() == [(7 * H, 'a'), (8 * H, 'b')] and sequence.held == 1
    assert sequence.offer(9 * H, 'd').admitted == [(9 * H, 'd')]
