"""The one error type of the report package: bad input, shown as one paragraph, exit 2."""


class ReportError(ValueError):
    """Bad input for a report (unknown sweep, experiment without runs, malformed plan)."""
