"""The exceptions of twr.

Every error twr raises on purpose derives from :class:`TwrError`, so ``except
twr.TwrError`` catches them all; each also derives from the built-in class a Python
programmer expects, so ``except ValueError`` or ``except OSError`` work as usual.
"""


class TwrError(Exception):
    """Base class of every error twr raises on purpose."""


class TwrValueError(TwrError, ValueError):
    """Bad input: wrong array rank or shape, a NaN, mismatched lengths or sample
    rates, an unknown window, estimator or preset. The message names the argument."""


class TwrFileError(TwrError, OSError):
    """A file could not be read or written (missing, unreadable, malformed, unknown
    extension). The message names the file and, where it applies, the key or line."""


class TwrFileNotFoundError(TwrFileError, FileNotFoundError):
    """A file to read does not exist."""


class RigError(TwrError, RuntimeError):
    """The rig refused to play a drive (wrong channels, over a limit, off the
    stroke), or a Python rig callable returned something that is not a response."""


class TwrInternalError(TwrError, RuntimeError):
    """A bug in twr (a Rust panic caught at the boundary): please report it."""
