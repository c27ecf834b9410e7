"""What the server's libraries log, said the way the app speaks: one line per event.

websockets logs a failed opening handshake (a tab closed while connecting, a port scanner, a
health check that opens a TCP connection and closes it) as an error with three chained
tracebacks; on the console of ``python -m app`` that reads as a crash. :func:`one_line_handshakes`
makes each such record one line: the message, the exception and its first cause.
"""
from __future__ import annotations

import logging

HANDSHAKE_LOGGERS = ("websockets.server", "websockets.asyncio.server")


class OneLine(logging.Filter):
    """Turn a record's traceback into ``message: Error: text (Cause: text)`` on the same line."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if exc is not None:
            cause = exc.__cause__ or exc.__context__
            while cause is not None and (cause.__cause__ or cause.__context__) is not None:
                cause = cause.__cause__ or cause.__context__  # the root: what really happened
            text = f"{record.getMessage()}: {type(exc).__name__}: {exc}"
            if cause is not None:
                text += f" ({type(cause).__name__}: {cause})"
            record.msg, record.args, record.exc_info, record.exc_text = text, (), None, None
        return True


def one_line_handshakes() -> None:
    """Install :class:`OneLine` on websockets' server loggers (idempotent)."""
    for name in HANDSHAKE_LOGGERS:
        logger = logging.getLogger(name)
        if not any(isinstance(f, OneLine) for f in logger.filters):
            logger.addFilter(OneLine())
