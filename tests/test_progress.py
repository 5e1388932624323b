"""Progress bars draw on a terminal and stay silent otherwise (CI logs stay quiet)."""

from __future__ import annotations

import io

from mcplan.progress import Progress, track


class FakeTty(io.StringIO):
    def isatty(self):
        return True


def test_bar_draws_on_a_terminal(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.delenv("MCPLAN_NO_PROGRESS", raising=False)
    out = FakeTty()
    with Progress("postures", total=4, stream=out) as bar:
        for _ in range(4):
            bar.advance()
    text = out.getvalue()
    assert "4/4" in text and "[" + "#" * 28 + "]" in text and text.endswith("\n")


def test_silent_under_ci_and_when_redirected(monkeypatch):
    monkeypatch.setenv("CI", "true")
    out = FakeTty()
    with Progress("x", total=2, stream=out) as bar:
        bar.advance(2)
    assert out.getvalue() == ""
    monkeypatch.delenv("CI")
    redirected = io.StringIO()
    with Progress("x", total=2, stream=redirected) as bar:
        bar.advance(2)
    assert redirected.getvalue() == ""


def test_track_yields_every_item():
    assert list(track(range(5), "t")) == [0, 1, 2, 3, 4]
