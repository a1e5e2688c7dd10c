"""Adapters to other suites (optional extras; nothing in the library imports them)."""
