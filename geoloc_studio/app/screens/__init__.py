"""Screens of the studio, each with its ``.tcss`` beside it."""
