"""Progress lines: at most one per interval, the end said once, an estimate of what is left, off when asked."""

from __future__ import annotations

from imuedge.core import progress
from imuedge.core.progress import Progress


def test_progress_says_how_far_and_what_is_left_and_the_end_once(capsys):
    with Progress("eval: scoring", total=4, every_s=0.0) as p:
        for name in "abcd":
            p.advance(name)
        p.at(4)  # a caller that keeps reporting after the end (a stream draining) adds nothing
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 4 and lines[0].startswith("eval: scoring: 1/4 (") and "left) — a" in lines[0]
    assert lines[-1].startswith("eval: scoring: 4/4 (took ")


def test_lines_are_spaced_by_the_interval_and_off_with_no_progress(capsys):
    with Progress("quantize", total=1000, every_s=3600.0) as p:
        for _ in range(999):
            p.advance()
    # the interval held every line back; leaving the block says where it ended
    assert capsys.readouterr().err.splitlines() == ["quantize: 999/1000 (took 0 s) — done"]
    p = Progress("quantize", total=2, every_s=3600.0)
    p.advance()
    assert capsys.readouterr().err == ""
    p.advance()
    assert "2/2 (took" in capsys.readouterr().err
    progress.set_enabled(False)
    try:
        with Progress("off", total=1, every_s=0.0) as p:
            p.advance()
        assert capsys.readouterr().err == ""
    finally:
        progress.set_enabled(True)
