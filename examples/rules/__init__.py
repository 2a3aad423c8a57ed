"""Trigger rules of one's own, written to the contract of protocol/rules.py (docs/rules.md)."""
