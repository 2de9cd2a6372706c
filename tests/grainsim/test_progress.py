"""The progress bar: exact lines with an injected clock, throttling, quiet mode."""

from __future__ import annotations

import io

import pytest

from grainsim.progress import Progress, format_duration, format_line


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_format_line_exact():
    assert format_line(3, 10, 1.5, "frames") == (
        "frames  3/10 [#######.................]  30%  1.50/s  ETA 0:05"
    )
    assert format_line(0, 10, None, "frames") == (
        "frames  0/10 [........................]   0%  --/s  ETA --"
    )
    assert format_line(10, 10, 2.0, "frames") == (
        "frames 10/10 [########################] 100%  2.00/s  ETA 0:00"
    )


@pytest.mark.parametrize(
    ("seconds", "text"), [(0, "0:00"), (0.2, "0:01"), (59, "0:59"), (61, "1:01"), (3725, "1:02:05")]
)
def test_format_duration(seconds, text):
    assert format_duration(seconds) == text


def test_bar_draws_rate_and_eta_from_the_clock():
    clock, out = FakeClock(), io.StringIO()
    bar = Progress(4, stream=out, clock=clock, min_interval_s=0.0)
    clock.t += 2.0
    bar.advance()  # 1 in 2 s: 0.5/s, 3 left: 6 s
    clock.t += 2.0
    bar.advance()
    bar.close()
    lines = out.getvalue().split("\r")[1:]
    assert lines[0].rstrip() == "frames 0/4 [........................]   0%  --/s  ETA --"
    assert lines[1].rstrip() == "frames 1/4 [######..................]  25%  0.50/s  ETA 0:06"
    assert lines[2].rstrip() == "frames 2/4 [############............]  50%  0.50/s  ETA 0:04"
    assert out.getvalue().endswith("ETA 0:04\n")
    assert len(lines) == 3  # close() does not repeat an unchanged line


def test_redraws_are_throttled_but_the_last_item_always_shows():
    clock, out = FakeClock(), io.StringIO()
    bar = Progress(3, stream=out, clock=clock, min_interval_s=1.0)
    clock.t += 0.1
    bar.advance()  # within 1 s of the first draw: not drawn
    clock.t += 0.1
    bar.advance()
    clock.t += 0.1
    bar.advance()  # the last item: drawn
    bar.close()
    lines = [s.rstrip() for s in out.getvalue().split("\r")[1:]]
    assert [line.split(" [")[0] for line in lines] == ["frames 0/3", "frames 3/3"]
    assert lines[-1].endswith("10.00/s  ETA 0:00")


def test_resumed_run_counts_only_new_items_in_the_rate():
    clock, out = FakeClock(), io.StringIO()
    bar = Progress(10, initial=6, stream=out, clock=clock, min_interval_s=0.0)
    clock.t += 4.0
    bar.advance(2)
    bar.close()
    last = out.getvalue().split("\r")[-1].rstrip()
    assert last == "frames  8/10 [###################.....]  80%  0.50/s  ETA 0:04"


def test_shorter_line_pads_over_the_previous():
    clock, out = FakeClock(), io.StringIO()
    bar = Progress(10, stream=out, clock=clock, min_interval_s=0.0)
    clock.t += 1.0
    bar.advance()
    first, second = out.getvalue().split("\r")[1:]
    assert len(second) >= len(first)


def test_quiet_writes_nothing():
    clock, out = FakeClock(), io.StringIO()
    with Progress(2, stream=out, clock=clock, enabled=False) as bar:
        bar.advance(2)
    assert out.getvalue() == ""


def test_bad_counts_are_refused():
    with pytest.raises(ValueError, match="initial=5, total=3"):
        Progress(3, initial=5, stream=io.StringIO())
