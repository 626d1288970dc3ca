"""meshcat visualisation: HTML animations and a live viewer (on loopback by default).

The viewer draws arrays: a model, sample times, configurations and the targets
to mark. It reads no experiment file and no run folder; recording a run folder
is :func:`pinodual.study.animation.record_run`.

- :mod:`pinodual.viz.scene`: :class:`Recorder`, a robot in a meshcat scene;
- :mod:`pinodual.viz.recording`: :func:`record`, one self-contained HTML file;
- :mod:`pinodual.viz.live`: :func:`show`, the live viewer;
- :mod:`pinodual.viz.visual_model`: the visual geometry, built or checked;
- :mod:`pinodual.viz.targets`: :func:`targets_from_errors`, where the markers go;
- :mod:`pinodual.viz.clip`, :mod:`pinodual.viz.objects`, :mod:`pinodual.viz.page`:
  the animation clip, the three.js objects and the recorded page.
"""

from typing import Any

from pinodual.viz.clip import MAX_FRAMES
from pinodual.viz.live import show
from pinodual.viz.recording import record
from pinodual.viz.scene import Recorder
from pinodual.viz.targets import targets_from_errors

__all__ = ["MAX_FRAMES", "Recorder", "record", "show", "targets_from_errors"]


def __getattr__(name: str) -> Any:
    """Deprecated names, forwarded to where they live now (with a ``DeprecationWarning``)."""
    if name == "record_run":
        import warnings

        warnings.warn("pinodual.viz.record_run is deprecated: reading a run folder belongs to "
                      "the study layer; use pinodual.study.animation.record_run",
                      DeprecationWarning, stacklevel=2)
        from pinodual.study.animation import record_run

        return record_run
    raise AttributeError(f"module 'pinodual.viz' has no attribute {name!r}")
