"""Gain providers: what turns a task error into a command (fixed K, NI-PID, adaptive)."""

from pinodual.control.gains.adaptive import AdaptiveGain
from pinodual.control.gains.fixed import FixedGain
from pinodual.control.gains.nipid import NIPID
from pinodual.control.gains.provider import GainProvider

__all__ = ["NIPID", "AdaptiveGain", "FixedGain", "GainProvider"]
