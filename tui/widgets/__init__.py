"""Widgets of the TUI: viewport, timeline, clip table, root-path mini map."""
