"""``mdof run`` with no scenario: the report's experiment set (issue 6 builds it out)."""

from __future__ import annotations

from .errors import MdofError


def main(args) -> int:
    raise MdofError("the report's experiment set is not built yet; run a scenario: "
                    "mdof run uncontrolled (list them with: mdof scenarios)")
