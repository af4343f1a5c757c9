"""``reload evaluate`` (filled in by the evaluation work)."""


def register(app) -> None:  # pragma: no cover - replaced below
    pass
