"""Output ids (``core/output_ids.py``): one per track lifetime, unique, not reused within the hold time."""

from __future__ import annotations

import numpy as np
import pytest

from stgnit_ros.core.output_ids import OutputIds, PublishedTracks

S = 1_000_000_000


def test_a_track_keeps_its_id_and_a_new_track_in_its_slot_gets_a_new_one() -> None:
    """Catches: ids re-derived per tick (they would change), or a slot's new track inheriting the old id."""
    ids = OutputIds(capacity=4, hold_ns=10 * S)
    first = ids.assign(np.array([0, 1]), np.array([3, 3]), np.array([5, 6]), now_ns=1 * S)
    assert len(set(first.tolist())) == 2  # two trackers' track 3: two output ids
    again = ids.assign(np.array([1, 0]), np.array([3, 3]), np.array([6, 5]), now_ns=2 * S)
    assert again.tolist() == first[::-1].tolist()
    restarted = ids.assign(np.array([0]), np.array([3]), np.array([9]), now_ns=3 * S)  # slot 0: same source id, new track
    other = ids.assign(np.array([0]), np.array([4]), np.array([9]), now_ns=4 * S)  # slot 0: another source id
    assert len({*first.tolist(), *restarted.tolist(), *other.tolist()}) == 4


def churn(hold_ns: int, last: int = 16) -> tuple[list[float], int]:
    """Slots 1 and 2 get a new track every second, slot 0 a long one that ends at 20 s (a new one follows), in the
    range ``[1, last]``; returns the gaps (s) between an id's last use and its next assignment, and the ids assigned."""
    ids = OutputIds(capacity=3, hold_ns=hold_ns, first=1, last=last)
    last_used: dict[int, int] = {}
    gaps = []
    for k in range(60):
        t = k * S
        epochs = np.array([0 if k < 20 else 20, 10 + k, 10 + k])
        before = set(int(i) for i in ids.ids[ids.ids > 0].tolist())
        out = ids.assign(np.array([0, 1, 2]), np.array([100, k, k]), epochs, now_ns=t)
        assert len(set(out.tolist())) == 3  # unique among the tracks held
        for new in set(out.tolist()) - before:
            if new in last_used:
                gaps.append((t - last_used[new]) / S)
        last_used.update({int(i): t for i in out.tolist()})
    return gaps, ids.assigned


def test_ids_are_not_reused_within_the_hold_time_even_when_the_range_wraps() -> None:
    """Catches: reuse of an id that ended less than hold_ns ago (a costmap could still hold it; without the hold
    the long track's id comes back 1 s after it ended), and a counter that does not wrap."""
    gaps, assigned = churn(hold_ns=5 * S)
    assert gaps and min(gaps) >= 5 and assigned == 2 + 2 * 60  # wrapped (60 s of churn in 16 ids), never early
    unheld, _ = churn(hold_ns=0)
    assert min(unheld) < 5  # the same churn without a hold reuses ids early: the check above can fail
    with pytest.raises(RuntimeError, match="no free output ids"):  # more held and held back than the range
        OutputIds(capacity=8, hold_ns=5 * S, first=1, last=6).assign(np.arange(8), np.arange(8), np.zeros(8), now_ns=0)


def test_released_slots_hold_their_ids_back() -> None:
    """Catches: release() freeing an id at once."""
    ids = OutputIds(capacity=2, hold_ns=3 * S, first=1, last=3)
    a = ids.assign(np.array([0, 1]), np.array([1, 2]), np.array([0, 0]), now_ns=0)
    ids.release(np.array([0]), now_ns=1 * S)
    b = ids.assign(np.array([0]), np.array([7]), np.array([1]), now_ns=1 * S)
    assert b[0] not in a.tolist()  # 1 and 2 are held back / held: 3
    ids.release(np.array([0]), now_ns=2 * S)
    c = ids.assign(np.array([0]), np.array([8]), np.array([2]), now_ns=3 * S + 1)
    assert c[0] == a[0]  # id 1 ended at 0 (last used): free again after 3 s; 2 is held, 3 ended at 1 s


def test_published_tracks_withdraws_only_tracks_gone_from_the_output() -> None:
    """Catches: a restarted track (same source key, new output id) withdrawn, which would delete its new markers."""
    pub = PublishedTracks(capacity=4, hold_ns=10 * S)
    ns = np.array(["front", "rear", "front"], dtype=object)
    out, w_out, w_ns, w_src = pub.update(np.array([0, 1, 2]), ns, np.array([1, 1, 2]), np.array([0, 0, 0]), 1 * S)
    assert len(set(out.tolist())) == 3 and len(w_out) == 0
    out2, w_out, w_ns, w_src = pub.update(np.array([0, 1]), ns[:2], np.array([1, 1]), np.array([0, 5]), 2 * S)
    assert out2[0] == out[0] and out2[1] not in out.tolist()  # rear 1 restarted: a new id
    assert w_out.tolist() == [out[2]] and w_ns.tolist() == ["front"] and w_src.tolist() == [2]


def test_source_namespaces_are_those_that_send_again_and_the_flags_follow_the_list() -> None:
    """Catches: a one-message namespace counted as a tracker, a source forgotten while it sends, flags cached past a
    change (a new source, a replaced or grown list)."""
    from stgnit_ros.core.sources import SourceNamespaces

    src = SourceNamespaces(limit=4)
    names = ["people", "junk1"]
    src.saw(["people", "junk1"], 1 * S)
    assert src.sources(names).tolist() == [False, False]
    src.saw(["people"], 2 * S)
    assert src.sources(names).tolist() == [True, False] and src.is_source("people")
    names.append("junk2")
    src.saw(["junk2"], 3 * S)
    assert src.sources(names).tolist() == [True, False, False]  # the grown list
    for k in range(3, 7):  # four made-up namespaces: the limit forgets the longest unseen, people keeps sending
        src.saw([f"junk{k}", "people"], (k + 1) * S)
    assert src.is_source("people") and not src.is_source("junk1")
    replaced = ["junk6", "people"]
    assert src.sources(replaced).tolist() == [False, True]
