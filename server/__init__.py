"""Bimanual: server package."""
