"""Bimanual: web package."""
