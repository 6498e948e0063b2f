"""The root of ``sim``'s named errors: ``except SimError`` catches every one of them.

Each error keeps a builtin base too (``ValueError`` for bad input, ``RuntimeError`` for a state
that cannot go on), so existing ``except ValueError`` clauses still hold.
"""

from __future__ import annotations


class SimError(Exception):
    """Raised by ``sim``: the message says what was expected and what came."""
