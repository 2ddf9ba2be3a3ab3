"""Orchestration at the top of the layering: perception + simulation over datasets."""
