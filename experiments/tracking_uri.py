"""What a tracking URI opens, from its text alone (no MLflow import): asked before MLflow loads."""
from __future__ import annotations

#: Tracking URI schemes MLflow serves with its SQLAlchemy store.
DATABASE_SCHEMES = ("sqlite", "postgresql", "mysql", "mssql")


def opens_database(uri: str | None) -> bool:
    """Whether MLflow serves tracking URI ``uri`` from its SQLAlchemy store (``sqlite:///...``,
    ``postgresql+psycopg2://...``: a database URL), not over HTTP or from files."""
    return str(uri or "").split(":", 1)[0].split("+", 1)[0].lower() in DATABASE_SCHEMES
