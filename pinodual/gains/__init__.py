"""Gain providers: what turns a task error into a command (fixed K, NI-PID)."""

from pinodual.gains.fixed import FixedGain
from pinodual.gains.nipid import NIPID
from pinodual.gains.provider import GainProvider

__all__ = ["NIPID", "FixedGain", "GainProvider"]
