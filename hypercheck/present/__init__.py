"""Rendering outcomes: JSON documents, terminal reports (rich), pictures (matplotlib) and spec summaries."""
