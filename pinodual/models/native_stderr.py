"""What Pinocchio's URDF parser (urdfdom) prints, captured and turned into one error line.

urdfdom reports a malformed file by printing ``Error: ...`` lines on the
process's standard error (file descriptor 2) before, or instead of, failing.
:func:`parse_quietly` runs a parser call with descriptor 2 sent to a temporary
file, so nothing reaches the terminal, and turns the first ``Error:`` line into
a :class:`~pinodual.ModelError` that names the file: a model that loads but
made the parser complain (a NaN in a visual origin, say) is refused too.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from collections.abc import Callable
from typing import TypeVar

from pinodual.exceptions import ModelError, PinodualError

__all__ = ["parse_quietly"]

T = TypeVar("T")

_CAPTURE_BYTES = 1 << 16
_LOCK = threading.Lock()  # descriptor 2 is one per process


def _parser_error(text: str) -> str | None:
    """The first two ``Error:`` lines urdfdom printed, without prefix, joined by ``"; "``.

    urdfdom's first line says what is wrong (``Unable to parse component
    [nan] ...``), its second where (``... for joint [a_joint2]``).
    """
    reasons = [" ".join(line.strip()[len("Error:"):].split()) for line in text.splitlines()
               if line.strip().startswith("Error:")]
    if not reasons:
        return None
    return "; ".join(r for r in reasons[:2] if r)[:300] or "unspecified"


def parse_quietly(call: Callable[[], T], source: str) -> T:
    """Run ``call`` (a Pinocchio URDF parser call) with its standard error captured.

    Raises:
        ModelError: The parser printed an ``Error:`` line (whether or not it
            then returned), or raised: ``"<source>: the URDF parser refused it:
            <its first error line>"``.
    """
    with _LOCK:
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            with tempfile.TemporaryFile() as capture:
                os.dup2(capture.fileno(), 2)
                failure: Exception | None = None
                try:
                    result = call()
                except Exception as exc:  # the parser's own ValueError / RuntimeError
                    failure = exc
                finally:
                    os.dup2(saved, 2)
                capture.seek(0)
                text = capture.read(_CAPTURE_BYTES).decode("utf-8", "replace")
        finally:
            os.close(saved)
    if isinstance(failure, PinodualError):
        raise failure
    reason = _parser_error(text)
    if reason is not None:
        raise ModelError(f"{source}: the URDF parser refused it: {reason}")
    if failure is not None:
        detail = " ".join(str(failure).split())[:200] or type(failure).__name__
        raise ModelError(f"{source}: the URDF parser refused it: {detail}")
    return result
