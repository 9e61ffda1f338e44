"""Local development and `make demo`: DEBUG on, safe defaults for every variable."""

from .base import *  # noqa: F403
