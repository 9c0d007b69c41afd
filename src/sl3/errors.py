"""Exceptions that the CLI maps to exit codes (2: bad input or usage, 1: anything else)."""

from __future__ import annotations


class SL3Error(Exception):
    """Base class of sl3's own errors."""


class UsageError(SL3Error):
    """Bad command-line usage or configuration (exit code 2)."""


class DataError(SL3Error):
    """Bad or missing input data (exit code 2). The message names the file, the record and the rule."""
