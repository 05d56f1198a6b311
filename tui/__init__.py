"""avatar's Textual TUI: archive, motion databases, settings, synthesis and playback.

Layout: `app.py` is a thin App (screens, bindings, the services it owns); one module per
screen in `screens/` and per widget in `widgets/`; `messages.py` holds the messages that
travel up (attributes go down, messages go up). Long work runs in thread workers that
report by message. tui/ never imports daemon/: they meet in the archive's index.
"""
