"""Terrain navigation on aerial imagery: images, labels, cell rewards, features (SPEC §5)."""
