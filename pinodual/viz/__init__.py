"""meshcat visualisation: HTML animations and a live viewer (on loopback by default).

The viewer draws arrays: a model, sample times, configurations and the targets
to mark. It reads no experiment file and no run folder; recording a run folder
is :func:`pinodual.study.animation.record_run`.
"""

from typing import Any

from pinodual.viz.scene import (
    MAX_FRAMES,
    Recorder,
    record,
    show,
    targets_from_errors,
)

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
