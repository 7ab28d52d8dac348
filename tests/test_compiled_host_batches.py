"""Which records a compiled-host process publishes at once and which it batches
(scara_bringup.compiled_host, docs/interfaces.md "Observation"), on the real record stream of the
compiled runner with all four blocks in the process: /clock (the graph's progress) goes at once,
everything else waits for a full batch or the last tick, in lockstep and in real time (smaller
batches). Per topic the order is the runner's."""

from __future__ import annotations

import pytest
from scara_bringup.compiled_host import _CLOCK_CID, BATCH_MESSAGES, REALTIME_BATCH_MESSAGES, CompiledHost
from scara_record.blockwriter import T
from testkit import compiled_runner, run_records

BLOCKS = ("main", "axis", "servo", "plant")


def _host(realtime: bool) -> tuple[CompiledHost, list[tuple[int, bytes]]]:
    """A CompiledHost around a runner, its publishers replaced by a list of (channel, CDR) sent."""
    h = CompiledHost.__new__(CompiledHost)
    h.runner, h.stats, h.realtime, h._local = compiled_runner(BLOCKS), None, realtime, set(BLOCKS)
    h._batch, h._batch_max = [], REALTIME_BATCH_MESSAGES if realtime else BATCH_MESSAGES
    sent: list[tuple[int, bytes]] = []
    h._pubc = {c: (lambda data, c=c: sent.append((c, data))) for c in T.values()}
    h._emit_status = lambda event: None
    return h, sent


def _step(h: CompiledHost, until: int) -> list[tuple[int, bytes]]:
    cr = h.runner
    cr.rec.clear()
    cr.run(until)
    made = run_records(cr)
    h._publish_records()
    return made


@pytest.mark.parametrize("realtime", [False, True], ids=["lockstep", "realtime"])
def test_clock_at_once_the_rest_in_batches_in_order(realtime):
    h, sent = _host(realtime)
    size = h._batch_max
    made, flushes = [], 0
    while not h.runner.done:
        before = len(sent)
        got = _step(h, h.runner.tick + 7)        # 7 ticks a run: ~20 messages
        made += got
        clocks = [m for m in got if m[0] == _CLOCK_CID]
        new = sent[before:]
        if len(new) == len(clocks):              # no flush: the run's /clock only, at once
            assert new == clocks
        else:                                    # a flush: the run's /clock first, then the batch in order
            flushes += 1
            assert new[:len(clocks)] == clocks and len(new) - len(clocks) >= size or h.runner.done
        assert len(h._batch) < size
    assert h._batch == []                        # the last tick flushed the batch
    assert flushes >= (2 if realtime else 1)
    assert sorted(sent) == sorted(made)          # every message, once
    for c in set(T.values()):                    # in the runner's order per topic
        assert [d for k, d in sent if k == c] == [d for k, d in made if k == c]
