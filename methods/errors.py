"""The one base class of errors a user can cause and fix, at the bottom of the stack.

A bad file, a bad calibration, a setting out of range: the message names the file, section or key and
the reason, so `bench` prints it as one line (exit status 2) instead of a traceback, which stays for
bugs. Both ``methods`` and ``benchmark`` derive their named errors from `BenchUserError`; this module
imports nothing of either.
"""

from __future__ import annotations

__all__ = ["BenchUserError"]


class BenchUserError(Exception):
    """An error in what the user gave (a file, a setting), not in the code; the message says which and why."""
