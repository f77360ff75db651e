"""Errors raised by :mod:`formats`.

Every error derives from :class:`FormatError`, mixed with the built-in exception that
fits, so that callers can catch either the package base or the built-in. Each message
names the file (or channel, or field) and states what was expected and what was found.

The hierarchy maps onto the CLI's exit codes (data.md):

* exit 3 (input missing, unreadable or not what was expected):
  :class:`LogNotFoundError`, :class:`LogIsDirectoryError`, :class:`LogUnreadableError`,
  :class:`NotMcapError`, :class:`UnsupportedLogError`, :class:`ChannelNotFoundError`,
  :class:`SchemaMismatchError`, :class:`FieldMissingError`, :class:`InputNotAFileError`;
* exit 4 (input damaged, data lost): every :class:`DamagedLogError`
  (:class:`TruncatedLogError`, :class:`CorruptLogError`, :class:`CorruptChunkError`,
  :class:`MessageDecodeError`);
* errors of the writing side (:class:`OutputExistsError`, :class:`UnwritableOutputError`,
  :class:`MessageEncodeError`, :class:`UnknownMessageTypeError`,
  :class:`WriterUsageError`, :class:`OutputIsInputError`) and of message definitions
  (:class:`MsgDefError`) are usage or programming errors.
"""

from __future__ import annotations

__all__ = [
    "ChannelNotFoundError",
    "CorruptChunkError",
    "CorruptLogError",
    "DamagedLogError",
    "FieldMissingError",
    "FormatError",
    "InputNotAFileError",
    "LogIsDirectoryError",
    "LogNotFoundError",
    "LogUnreadableError",
    "MessageDecodeError",
    "MessageEncodeError",
    "MsgDefError",
    "NotMcapError",
    "OutputExistsError",
    "OutputIsInputError",
    "SchemaMismatchError",
    "TruncatedLogError",
    "UnknownMessageTypeError",
    "UnsupportedLogError",
    "UnwritableOutputError",
    "WriterUsageError",
]


class FormatError(Exception):
    """Base of every error raised by :mod:`formats`."""


# --- opening a log -------------------------------------------------------------------


class LogNotFoundError(FormatError, FileNotFoundError):
    """The log file does not exist."""


class LogIsDirectoryError(FormatError, IsADirectoryError):
    """A directory was given where a log file was expected."""


class InputNotAFileError(FormatError, OSError):
    """An input is not a regular file (a FIFO, a device, a socket): refused unread."""


class LogUnreadableError(FormatError, OSError):
    """The log file exists but cannot be read (permissions, I/O error)."""


class NotMcapError(FormatError, ValueError):
    """The file is empty or does not start with the MCAP magic bytes."""


class UnsupportedLogError(FormatError, ValueError):
    """The log is valid MCAP but uses something this package cannot read (lz4 chunks,
    a message encoding other than CDR, a schema encoding other than ros2msg)."""


# --- damaged logs ----------------------------------------------------------------------


class DamagedLogError(FormatError, ValueError):
    """The log is an MCAP file, but part of it is damaged and data would be lost.

    Open the log with ``LogReader(path, allow_damaged=True)`` to read the intact part,
    or write a repaired copy with :func:`formats.recover`.
    """


class TruncatedLogError(DamagedLogError):
    """The log ends early (cut at some byte, for example by a crash or a full disk)."""


class CorruptLogError(DamagedLogError):
    """A record of the log is malformed or fails its CRC (other than a chunk's data)."""


class CorruptChunkError(CorruptLogError):
    """A chunk's data fails its CRC, does not decompress or holds malformed records."""


class MessageDecodeError(CorruptLogError):
    """A message's CDR payload does not match the schema of its channel."""


# --- what the caller asked for ---------------------------------------------------------


class ChannelNotFoundError(FormatError, LookupError):
    """The log has no channel with the requested topic."""


class SchemaMismatchError(FormatError, ValueError):
    """A channel's schema or encoding is not the one the caller expects."""


class FieldMissingError(FormatError, LookupError):
    """A requested field does not exist in the channel's message type."""


# --- message definitions ---------------------------------------------------------------


class MsgDefError(FormatError, ValueError):
    """A ``ros2msg`` message definition (or schema text) cannot be parsed or resolved."""


class UnknownMessageTypeError(FormatError, LookupError):
    """The message type is not in the registry."""


# --- writing ---------------------------------------------------------------------------


class OutputExistsError(FormatError, FileExistsError):
    """The output file exists and ``overwrite=False``."""


class UnwritableOutputError(FormatError, OSError):
    """The output cannot be written (missing or read-only directory, disk full, ...)."""


class MessageEncodeError(FormatError, ValueError):
    """A message (or a column) does not fit its message type."""


class WriterUsageError(FormatError, ValueError):
    """The writer was used wrongly: bad argument, closed writer, unknown channel id,
    duplicate topic."""


class OutputIsInputError(WriterUsageError):
    """An output path names one of the command's inputs (the same path, a symbolic or a
    hard link to it): refused whether or not outputs may be replaced."""
