"""meshcat visualisation: self-contained HTML animations and a live viewer on 127.0.0.1."""

from pinodual.viz.scene import Recorder, record, record_run, show, targets_from_errors

__all__ = ["Recorder", "record", "record_run", "show", "targets_from_errors"]
