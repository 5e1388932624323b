"""Synthetic climbing demonstrations in the real file formats (``mcplan synth``).

``generate(out_dir, seed=..., body_height=..., table=(depth, width, height), params=...)``
writes xsens.mvnx, optitrack.csv, scene.yaml and truth/ (see truth/README.md in any
generated folder).  ``params`` is the ``synth`` section of config/defaults.yaml.
This package is a data generator: it shares no code or thresholds with stages/.
"""

from mcplan.synth.generate import generate

__all__ = ["generate"]
