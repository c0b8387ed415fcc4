"""JSON text from users parsed without surprises: nesting too deep for the parser and numbers
with more digits than Python converts become the usual `json.JSONDecodeError` (with a message
that says so), so every reader's existing one-sentence error covers them."""

from __future__ import annotations

import json
from typing import Any


def loads(text: str) -> Any:
    """json.loads, raising json.JSONDecodeError for every malformed document."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        raise
    except RecursionError:
        raise json.JSONDecodeError("it is nested too deeply", text, 0) from None
    except ValueError:  # an integer with more digits than int() takes
        raise json.JSONDecodeError("a number has too many digits", text, 0) from None
