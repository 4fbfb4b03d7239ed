"""The small error hierarchy of causalnav.

Every error a user can cause is a :class:`CausalNavError`, and each subclass is also a
built-in (``ValueError``), so ordinary ``except ValueError`` clauses keep working. Messages
say what was received, what was expected and what to do. The CLI prints ``str(err)`` and
exits 2; dashboard pages show ``st.error(str(err))``. Neither shows a traceback.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "CausalNavError",
    "BundleError",
    "Problem",
    "ConfigError",
    "ModelError",
    "NotFittedError",
]


class CausalNavError(Exception):
    """Root of every error causalnav raises on purpose."""


@dataclass(frozen=True)
class Problem:
    """One problem found while validating input.

    Attributes
    ----------
    message : str
        What is wrong and how to fix it.
    file : str or None
        The file (inside the bundle) the problem is in.
    sample_id : str or None
        The sample the problem concerns, when there is one.
    column : str or None
        The column the problem concerns, when there is one.
    row : int or None
        The 0-based data row in the episodes table (header excluded), when there is one.
    """

    message: str
    file: str | None = None
    sample_id: str | None = None
    column: str | None = None
    row: int | None = None

    def __str__(self) -> str:
        where = []
        if self.file is not None:
            where.append(f"file {self.file}")
        if self.sample_id is not None:
            where.append(f"sample {self.sample_id}")
        if self.column is not None:
            where.append(f"column {self.column}")
        if self.row is not None:
            where.append(f"row {self.row}")
        prefix = f"[{', '.join(where)}] " if where else ""
        return prefix + self.message


class BundleError(CausalNavError, ValueError):
    """A dataset bundle (or a file in it) is missing, unreadable or invalid.

    Parameters
    ----------
    problems : list of Problem or str
        Every problem found; validation collects all of them before raising.
    source : str
        The bundle path or upload name, for the message.
    """

    def __init__(self, problems, source: str = "bundle"):
        self.problems = [p if isinstance(p, Problem) else Problem(str(p)) for p in problems]
        self.source = source
        n = len(self.problems)
        head = f"{source}: {n} problem{'s' if n != 1 else ''} found"
        shown = self.problems[:50]
        lines = [head] + [f"  - {p}" for p in shown]
        if n > len(shown):
            lines.append(f"  ... and {n - len(shown)} more")
        super().__init__("\n".join(lines))

    def __reduce__(self):
        # rebuilt from its problems (a worker process, a forked test child): Exception's own
        # reduce would call __init__ with the message as the only problem
        return type(self), (self.problems, self.source)


class ConfigError(CausalNavError, ValueError):
    """An argument or setting is impossible (e.g. epsilon outside (0, 1), Λ < 2).

    ``params`` names the parameter(s) the message is about (e.g. ``("epsilon",)``), so that
    a front end can say how to set them (the CLI adds the option); empty when none is.
    """

    def __init__(self, *args, params: tuple[str, ...] = ()):
        super().__init__(*args)
        self.params = tuple(params)


class ModelError(CausalNavError, ValueError):
    """A model artifact is from another version, corrupted, or does not fit the data."""


class NotFittedError(CausalNavError, ValueError, AttributeError):
    """An estimator was used before ``fit`` (scikit-learn's contract)."""
