"""Bimanual: sim package."""
