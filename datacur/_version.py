"""The package version, on the ground floor so that every module can name it without importing the
package root (which re-exports the whole public API)."""

__version__ = "0.1.0"
