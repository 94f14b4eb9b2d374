"""The package version, at the bottom so that every layer may cite it."""

__version__ = "0.3.0"
