"""The failures a user can cause or meet, in one place: bad input, a missing aircraft, an output that
cannot be written, a trim that does not converge.

``conex-jsb`` prints an expected failure as one line naming its cause (the field or folder, the value,
what is allowed) and exits 2; with ``--debug`` it shows the traceback. Everything else is a bug and
keeps its traceback. The library's input checks raise ``ValueError`` (``ConfigError``, the run-file and
telemetry errors are ``ValueError``\\ s too) and the JSBSim adapter's ``PropertyError`` derives from
:class:`ExpectedFailure`; :data:`EXPECTED` is the tuple the command line catches.
"""

from __future__ import annotations


class ExpectedFailure(Exception):
    """A failure the user can act on; the message names the cause on one line."""


class ConfigError(ExpectedFailure, ValueError):
    """A configuration value is unknown, mistyped or out of range. The message names the key, value and range."""


class TrimError(ExpectedFailure, ValueError):
    """The host trim or the load's equilibrium did not converge (e.g. a control on its limit under a load too
    heavy or too draggy)."""


class OutputError(ExpectedFailure, OSError):
    """An output cannot be written: its folder is missing, not a folder, or not writable."""

    def __str__(self) -> str:     # OSError would format (errno, strerror); show the message plainly
        return str(self.args[0])


# What ``conex-jsb`` reports in one line (exit 2). OSError: an input that cannot be read or an output that
# cannot be written (the message names the file); ValueError: the library's input checks.
EXPECTED: tuple[type[BaseException], ...] = (ExpectedFailure, ValueError, OSError)
