"""Synthetic climbing demonstrations in the real file formats (``mcplan synth``).

``generate(out_dir, seed=..., body_height=..., table=(depth, width, height), params=...)``
writes xsens.mvnx, optitrack.csv, scene.yaml and truth/ (see truth/README.md in any
generated folder).  ``params`` is the ``synth`` section of config/defaults.yaml.
This package is a data generator: it shares no code or thresholds with stages/.
"""

__all__ = ["generate"]


def __getattr__(name: str):
    # imported on first use: `mcplan --help` and every other command build their parser through mcplan.synth.cli
    if name == "generate":
        from mcplan.synth.generate import generate
        globals()["generate"] = generate  # the function, not the submodule the import also bound here
        return generate
    raise AttributeError(name)
