"""Checkpoints for the cartseesaw lab sheets.

A sheet's *stub* cell sets each answer to ``TODO``; the teacher's answer cell that follows sets it
for real (the student version has only the stub). A checkpoint cell then calls :func:`answered`
with the names it needs and ``assert``-s what the student should have found:

- an unanswered task stops the sheet with :class:`TaskNotDone`, naming the task and the variable;
- a wrong finding stops it with an ``AssertionError`` that says what was expected.

Either way the sheet fails, so a teacher (and CI) sees at once that every checkpoint holds.
"""

from __future__ import annotations

TODO = Ellipsis
"""The value of an answer the student has not given yet."""


class TaskNotDone(AssertionError):
    """A checkpoint needs an answer that is still ``TODO``."""


def answered(task: str, **values: object) -> None:
    """Raise :class:`TaskNotDone` if any of ``values`` is still ``TODO``.

    Parameters
    ----------
    task : str
        The task the values belong to, e.g. ``"2.1"``.
    **values
        The student's answers, by name.
    """
    missing = [name for name, value in values.items() if value is TODO]
    if missing:
        raise TaskNotDone(
            f"task {task} is not done yet: set {', '.join(missing)} in the cell above "
            "(the sheet stops at its first unanswered checkpoint)"
        )


def close(got: float, expected: float, rtol: float = 0.0, atol: float = 0.0) -> bool:
    """``|got − expected| <= atol + rtol·|expected|``, for checkpoints that compare numbers."""
    return abs(float(got) - float(expected)) <= atol + rtol * abs(float(expected))
