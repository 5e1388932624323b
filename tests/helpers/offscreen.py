"""``needs_gl``: skip a test that renders when this machine has no offscreen OpenGL (EGL or OSMesa)."""

from __future__ import annotations

import pytest

from mcplan.render import OffscreenUnavailable, gl_context


def offscreen_missing() -> str | None:
    """Why no offscreen OpenGL context can be made here (None: one can)."""
    try:
        gl_context(8, 8).free()
    except OffscreenUnavailable as exc:
        return str(exc)
    return None


MISSING = offscreen_missing()
needs_gl = pytest.mark.skipif(MISSING is not None, reason=f"no offscreen OpenGL here: {MISSING}")
