"""The one error every trajectory reader raises on bad input."""

from __future__ import annotations


class TrajectoryError(ValueError):
    """A recording that cannot be read or scored as it is.

    The message is one line naming the file, and the column and row where they are known,
    so that the CLI can print it as it is (exit code 2) and a user can fix the input.

    Attributes:
        file: the file (or ``archive:member``) at fault.
        column: the source column at fault, if any.
        row: 1-based data row (the header is not counted), if known.
    """

    def __init__(
        self, file: str, message: str, *, column: str | None = None, row: int | None = None
    ) -> None:
        self.file = file
        self.column = column
        self.row = row
        where = file
        if column is not None:
            where += f", column {column!r}"
        if row is not None:
            where += f", row {row}"
        super().__init__(" ".join(f"{where}: {message}".split()))
