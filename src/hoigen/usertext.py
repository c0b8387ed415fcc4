"""Text that leaves hoigen: secrets redacted from everything persisted or printed, and user text
made inert for the terminal (no rich markup, no control codes, a capped length).

`redact` is the one redaction of secrets (the values of SECRET_ENV_VARS and any `add_secret`);
`for_console` is the one sanitizer of user text shown on the console.
"""

from __future__ import annotations

import os
import unicodedata

from rich.markup import escape

# Environment variables whose values are secrets and never appear in a file or on the console.
SECRET_ENV_VARS = ("OPENAI_API_KEY",)
# Shorter values are not treated as secrets: redacting "1" or "x" would mangle every message.
MIN_SECRET_CHARS = 6
REDACTED = "***"
# How much of one piece of user text (a name, a path, an instruction) a message echoes.
MAX_ECHO_CHARS = 200
# The longest message the console shows; longer ones are cut with a note.
MAX_MESSAGE_CHARS = 2000
_ELLIPSIS = "…"

_extra_secrets: set[str] = set()


def add_secret(value: str | None) -> None:
    """Treat `value` (an API key given other than through the environment) as a secret."""
    if value and len(value) >= MIN_SECRET_CHARS:
        _extra_secrets.add(value)


def secrets() -> list[str]:
    """The secret values known now, longest first (so a key inside another is fully covered)."""
    found = {os.environ.get(name) or "" for name in SECRET_ENV_VARS} | _extra_secrets
    return sorted((s for s in found if len(s) >= MIN_SECRET_CHARS), key=len, reverse=True)


def redact(text: str) -> str:
    """`text` with every known secret value replaced by ***."""
    for secret in secrets():
        text = text.replace(secret, REDACTED)
    return text


def cap(text: str, limit: int = MAX_ECHO_CHARS) -> str:
    """`text` cut to `limit` characters, with an ellipsis and the number left off."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}{_ELLIPSIS} ({len(text) - limit} more characters)"


def shorten_message(message: str, limit: int = MAX_MESSAGE_CHARS) -> str:
    """A message cut to about `limit` characters in the middle, so that its start (what is wrong)
    and its end (what to do) both stay."""
    if len(message) <= limit:
        return message
    head, tail = message[: limit * 2 // 3], message[-(limit // 4):]
    return f"{head}{_ELLIPSIS} ({len(message) - len(head) - len(tail)} characters left out) {_ELLIPSIS}{tail}"


def printable(text: str) -> str:
    """`text` without control codes: tabs and line breaks become spaces, other control and
    format characters (escape sequences, bidi overrides) become U+FFFD."""
    out = []
    for ch in text:
        if ch in "\t\n\r":
            out.append(" ")
        elif unicodedata.category(ch) in ("Cc", "Cf"):
            out.append("\ufffd")
        else:
            out.append(ch)
    return "".join(out)


def plain(value: object, limit: int | None = MAX_ECHO_CHARS) -> str:
    """User text for a message or a plain (markup=False) print: redacted, printable, capped."""
    text = printable(redact(str(value)))
    return cap(text, limit) if limit is not None else text


def for_console(value: object, limit: int | None = MAX_ECHO_CHARS) -> str:
    """User text to put inside a rich markup string: `plain`, with markup escaped."""
    return escape(plain(value, limit))
