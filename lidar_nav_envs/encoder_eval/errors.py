"""The errors of the encoder benchmark: each names the input that is unusable."""

from __future__ import annotations


class BenchmarkError(ValueError):
    """A benchmark input (encoder, RL results folder) is unusable; the message names it."""


class EncoderError(BenchmarkError):
    """An encoder cannot be loaded or does not fit the dataset (the message names both)."""


__all__ = ["BenchmarkError", "EncoderError"]
