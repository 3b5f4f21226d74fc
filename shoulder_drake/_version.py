"""The package version (one place; the studies stamp it into their outputs)."""

__version__ = "0.1.0"
