"""Option values in spec strings (``"ucb:c=2"``, ``"disk:coverage=0.1"``): read and written.

A leaf module: the policy registry and the component families parse their specs' values here,
so that both read ``c=2`` the same way.
"""

from __future__ import annotations

import importlib
import inspect
import re
from functools import lru_cache
from typing import Any

from crnsim.errors import ConfigError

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


def first_line(exc: BaseException) -> str:
    """``Type: the first line of the message`` of an exception."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def import_attr(module: str, attr: str, what: str, unknown: str) -> Any:
    """``attr`` (dotted) of ``module``, imported for a spec's import path; every failure a
    one-line :class:`ConfigError` starting with ``what`` (``unknown``: the whole message
    when ``module`` itself does not exist). Importing runs the module's top-level code."""
    try:
        obj: Any = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module.startswith(exc.name):
            raise ConfigError(unknown) from None
        raise ConfigError(f"{what}: cannot import {module}: {first_line(exc)}") from None
    except (Exception, SystemExit) as exc:  # a module that raises or exits as it is imported
        raise ConfigError(f"{what}: cannot import {module}: {first_line(exc)}") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ConfigError(f"{what}: module {module} has no {attr!r}") from None
    return obj
