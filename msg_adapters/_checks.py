"""Shared input checks for the adapters (private).

Encoders refuse non-finite numbers so that no node ever publishes NaN or Inf;
decoders return what the message holds and leave the judging to the caller.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def vector(value: Any, length: int, name: str, *, finite: bool = True) -> np.ndarray:
    """``value`` as a fresh read-only float64 array of shape ``(length,)``.

    Raises ValueError naming ``name`` when the shape is wrong or, with ``finite``,
    when an element is NaN or infinite.
    """
    try:
        array = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not a numeric vector ({exc})") from None
    if array.shape != (length,):
        raise ValueError(f"{name}: expected {length} values, got {array.size}")
    if finite and not np.all(np.isfinite(array)):
        raise ValueError(f"{name}: non-finite value in {array.tolist()}")
    array.setflags(write=False)
    return array


def scalar(value: Any, name: str, *, finite: bool = True) -> float:
    """Return ``value`` as a Python float.

    ValueError naming ``name`` if it is not numeric or, with ``finite``, not finite.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: not a number: {value!r}") from None
    if finite and not math.isfinite(number):
        raise ValueError(f"{name}: non-finite value {number}")
    return number


def integer(value: Any, name: str) -> int:
    """``value`` as a Python int (bool refused; floats only when integral)."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}: expected an integer, got a bool")
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)) and float(value).is_integer():
        return int(value)
    raise ValueError(f"{name}: expected an integer, got {value!r}")


def text(value: Any, name: str) -> str:
    """``value`` as a str; ValueError naming ``name`` otherwise.

    A NUL character is refused too (a ROS string is cut at it in serialization), and so is a
    string that has no UTF-8 form (a lone surrogate), which serialization cannot encode.
    """
    if not isinstance(value, str):
        raise ValueError(f"{name}: expected a string, got {type(value).__name__}")
    if "\x00" in value:
        raise ValueError(f"{name}: a ROS string cannot hold NUL (it would be cut there)")
    if not value.isascii():
        try:
            value.encode("utf-8")
        except UnicodeEncodeError as exc:
            raise ValueError(f"{name}: not encodable as UTF-8 ({exc.reason})") from None
    return value
