"""Option values in spec strings (``"ucb:c=2"``, ``"disk:coverage=0.1"``): read and written.

A leaf module: the policy registry and the component families parse their specs' values here,
so that both read ``c=2`` the same way.
"""

from __future__ import annotations

import inspect
import re
from functools import lru_cache
from typing import Any

_INT = re.compile(r"^[+-]?\d+$")


def parse_value(text: str) -> Any:
    """An option value: ``true``/``false``, an int, a float, a quoted or bare string."""
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    if _INT.match(text):
        return int(text)
    try:
        return float(text)
    except ValueError:
        return text


def format_value(value: Any) -> str:
    """The spec text of an option value; :func:`parse_value` reads it back."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and value.is_integer() and abs(value) < 2**53:
        return str(int(value))
    if isinstance(value, str):
        plain = value and not set(value) & set(",=:'\" ") and parse_value(value) == value
        return value if plain else repr(value)
    return repr(value)


@lru_cache(maxsize=256)
def _cached_signature(obj: Any) -> inspect.Signature:
    return inspect.signature(obj)


def signature(obj: Any) -> inspect.Signature:
    """``inspect.signature(obj)``, remembered per object: a spec is resolved once per run,
    and reading a signature cost more than a millisecond of it."""
    try:
        return _cached_signature(obj)
    except TypeError as exc:  # unhashable: read it each time
        if "unhashable" not in str(exc):
            raise
        return inspect.signature(obj)
