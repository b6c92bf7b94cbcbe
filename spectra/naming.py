"""Close matches for unknown names, in one format for every error message."""

from __future__ import annotations

import difflib
from typing import Any, Iterable


def did_you_mean(word: Any, choices: Iterable[Any], *, n: int = 3, cutoff: float = 0.5) -> str:
    """``" (did you mean 'a', 'b'?)"`` with up to ``n`` of ``choices`` close to ``word``
    (``difflib.get_close_matches``, case-insensitive, the choices' own spelling shown), or ``""``
    when none is close. Appended to an error message after the unknown name."""
    by_lower = {}
    for c in choices:
        by_lower.setdefault(str(c).lower(), str(c))
    close = difflib.get_close_matches(str(word).lower(), list(by_lower), n=n, cutoff=cutoff)
    if not close:
        return ""
    return " (did you mean " + ", ".join(repr(by_lower[c]) for c in close) + "?)"
