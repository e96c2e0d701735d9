"""Agents of the working-memory graph (DSR)."""
