"""A minimal scene.yaml for tests that build their own demo folder (human and robot obstacles only)."""

MINIMAL_SCENE = """\
human:
  body_height: 1.75
  obstacle: {size: [0.8, 3.8, 0.65]}
robot:
  obstacle: {size: [0.8, 1.2, 0.25]}
"""
