"""The `avatar` command line: a thin layer over engine/, daemon/ and tui/."""
