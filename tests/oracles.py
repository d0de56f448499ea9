"""Slow, obvious, plain-Python versions of every numba kernel, for the tests to compare against.

Each oracle follows the documented equations line by line, with no vectorisation and no numba.
"""

from __future__ import annotations
