"""Imported only by the worker fork server: warm the engine's caches once (the maximal
skeleton, read from its TOML file), so every forked worker starts with them."""

try:
    import engine

    engine.load_skeleton("human")
except Exception:  # noqa: BLE001 - a warm cache is an optimisation; the worker works without it
    pass
