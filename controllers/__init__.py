"""The controllers, one per file, and the registry naming them per model."""

from controllers.registry import controller_names, make_controller

__all__ = ["controller_names", "make_controller"]
