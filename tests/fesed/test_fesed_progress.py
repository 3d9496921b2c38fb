"""Progress bar: a line per 10 % in logs, carriage-return redraws on a terminal, with wall time and ETA."""

import io

from fesed.runs.progress import Progress, format_duration


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_log_gets_a_line_every_ten_percent():
    stream = io.StringIO()
    bar = Progress(1.0, label="bed", stream=stream, delay=0.0)
    for k in range(1, 1001):
        bar.update(k / 1000)
    bar.close(1.0)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 10 and "\r" not in stream.getvalue()
    assert lines[4].startswith("bed") and " 50.0%" in lines[4] and "ETA" in lines[4] and "wall" in lines[4]


def test_terminal_redraws_in_place():
    stream = Tty()
    bar = Progress(2.0, stream=stream, delay=0.0, min_interval=0.0)
    bar.update(1.0)
    bar.close(2.0)
    text = stream.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and "[" in text and "t = 1 / 2 s" in text


def test_quiet_when_disabled_or_short():
    stream = io.StringIO()
    Progress(1.0, stream=stream, enabled=False, delay=0.0).update(0.5)
    short = Progress(1.0, stream=stream, delay=60.0)
    short.update(1.0)
    short.close(1.0)
    assert stream.getvalue() == ""


def test_format_duration():
    assert (
        format_duration(4.25) == "4.2s"
        and format_duration(187) == "3m07s"
        and format_duration(7500) == "2h05m"
    )
