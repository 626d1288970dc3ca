"""meshcat visualisation: HTML animations and a live viewer (on loopback by default)."""

from pinodual.viz.scene import (
    MAX_FRAMES,
    Recorder,
    record,
    record_run,
    show,
    targets_from_errors,
)

__all__ = ["MAX_FRAMES", "Recorder", "record", "record_run", "show", "targets_from_errors"]
