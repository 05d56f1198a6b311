"""One module per screen. The app's SCREENS registry in tui/app.py names them."""
