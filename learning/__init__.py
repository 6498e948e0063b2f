"""Bimanual: learning package."""
