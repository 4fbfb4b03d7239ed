"""Parameter checks, written once: what a public function does with its arguments on entry.

In the spirit of scikit-learn's ``sklearn.utils._param_validation``: a public function (or an
estimator's ``fit``) checks each argument once, with these helpers, and from then on trusts
it; the private helpers it calls do not check again.

Every failure is a :class:`~causalnav.exceptions.ConfigError` whose message reads
``name=value: expected ...`` and whose ``params`` names the parameter. The messages speak the
API's language (parameter names); the CLI, which knows which option sets which parameter,
adds the option when it prints the error.

>>> check_interval("epsilon", 0.9, 0, 1)
0.9
>>> check_int("min_support", -1, low=0)
Traceback (most recent call last):
...
causalnav.exceptions.ConfigError: min_support=-1: expected an int >= 0.
>>> check_choice("mode", "fast", ("realisable", "paper"))
Traceback (most recent call last):
...
causalnav.exceptions.ConfigError: mode='fast': expected one of realisable, paper.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from .exceptions import ConfigError

__all__ = [
    "check_choice",
    "check_interval",
    "check_int",
    "check_epsilon",
    "check_min_support",
    "invalid",
    "Problems",
]

_CLOSED = ("neither", "left", "right", "both")


def invalid(name: str, value: Any, expected: str, hint: str | None = None) -> ConfigError:
    """The error for ``name=value`` that is not ``expected`` (returned, for ``raise``)."""
    text = f"{name}={value!r}: expected {expected}"
    return ConfigError(text + (f" ({hint})." if hint else "."), params=(name,))


def check_choice(name: str, value: Any, choices: Iterable, *, hint: str | None = None):
    """``value`` if it is one of ``choices`` (same type and equal), else a ConfigError.

    >>> check_choice("estimator", "bdeu", ("mle", "bdeu"))
    'bdeu'
    """
    choices = tuple(choices)
    for choice in choices:
        if type(choice) is type(value) and choice == value:
            return choice
    raise invalid(name, value, "one of " + ", ".join(str(c) for c in choices), hint)


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def _interval_text(low, high, closed: str) -> str:
    lo_in = closed in ("left", "both")
    hi_in = closed in ("right", "both")
    if low is not None and high is not None:
        if not lo_in and not hi_in:
            return f"strictly between {low:g} and {high:g}"
        return f"in {'[' if lo_in else '('}{low:g}, {high:g}{']' if hi_in else ')'}"
    if low is not None:
        return f"{'>=' if lo_in else '>'} {low:g}"
    if high is not None:
        return f"{'<=' if hi_in else '<'} {high:g}"
    return ""


def _inside(value, low, high, closed: str) -> bool:
    lo_in = closed in ("left", "both")
    hi_in = closed in ("right", "both")
    return (low is None or (value >= low if lo_in else value > low)) and (
        high is None or (value <= high if hi_in else value < high)
    )


def check_interval(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    closed: str = "neither",
    hint: str | None = None,
    expected: str | None = None,
) -> float:
    """``value`` as a float if it is a finite real number (not a bool) in the interval.

    ``closed`` says which bounds belong to it: ``"neither"`` (default), ``"left"``,
    ``"right"`` or ``"both"``; a bound of None is unbounded. ``expected`` replaces the
    generated description (``"a number strictly between 0 and 1"``).

    >>> check_interval("fps", 50, 0, 50, closed="right")
    50.0
    """
    if closed not in _CLOSED:  # pragma: no cover - a bug in the caller
        raise ValueError(f"closed={closed!r}: expected one of {', '.join(_CLOSED)}")
    if _is_real(value) and _inside(value, low, high, closed):
        return float(value)
    where = _interval_text(low, high, closed)
    raise invalid(name, value, expected or f"a number{' ' + where if where else ''}", hint)


def check_int(
    name: str,
    value: Any,
    low: int | None = None,
    high: int | None = None,
    *,
    hint: str | None = None,
    expected: str | None = None,
) -> int:
    """``value`` as an int if it is an integer (numpy's too, never a bool) in
    ``low..high`` (both included; None is unbounded).

    >>> check_int("n_init", 10, low=1)
    10
    """
    if (
        isinstance(value, numbers.Integral)
        and not isinstance(value, bool)
        and _inside(value, low, high, "both")
    ):
        return int(value)
    if expected is None:
        where = _interval_text(low, high, "both")
        if low is not None and high is not None:
            where = f"in {low}..{high}"
        expected = f"an int{' ' + where if where else ''}"
    raise invalid(name, value, expected, hint)


# The two thresholds every counterfactual search shares (paper Alg. 2; docs/counterfactuals.md).


def check_epsilon(epsilon: Any) -> float:
    """The success threshold: P > epsilon, 0 < epsilon < 1."""
    return check_interval(
        "epsilon", epsilon, 0, 1, hint="success is P > epsilon; the paper uses 0.9"
    )


def check_min_support(min_support: Any) -> int:
    """The support threshold: a state counts only if seen more than m times in training."""
    return check_int(
        "min_support",
        min_support,
        low=0,
        hint="a state counts only if seen more than min_support times in "
        "training; the paper uses 5",
    )


class Problems:
    """Run several checks, keep every failure, and raise them together as one ConfigError.

    >>> p = Problems("cannot explain")
    >>> p.check(check_epsilon, 2.0)
    >>> p.check(check_min_support, 5)
    5
    >>> p.raise_if_any()
    Traceback (most recent call last):
    ...
    causalnav.exceptions.ConfigError: cannot explain: epsilon=2.0: expected a number strictly
      between 0 and 1 (success is P > epsilon; the paper uses 0.9).
    """

    def __init__(self, what: str):
        self.what = what
        self.messages: list[str] = []
        self.params: list[str] = []

    def check(self, check: Callable, *args, **kwargs):
        """``check(*args, **kwargs)``, or None (the problem kept) when it raises ConfigError."""
        try:
            return check(*args, **kwargs)
        except ConfigError as err:
            self.add(str(err), getattr(err, "params", ()))
            return None

    def add(self, message: str, params: Sequence[str] = ()) -> None:
        self.messages.append(message)
        self.params.extend(params)

    def __bool__(self) -> bool:
        return bool(self.messages)

    def raise_if_any(self) -> None:
        if not self.messages:
            return
        text = (
            f"{self.what}: {self.messages[0]}"
            if len(self.messages) == 1
            else f"{self.what}:\n  - " + "\n  - ".join(self.messages)
        )
        raise ConfigError(text, params=tuple(dict.fromkeys(self.params)))
