"""Screens: the main console, help, pose editor, port chooser and the confirmation dialog."""
