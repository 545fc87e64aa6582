"""The package version, importable without importing the package root (trajectory files stamp it)."""

__version__ = "0.1.0"
