"""Paper-reproduction studies (catenary-cosim study ...)."""
from __future__ import annotations


def add_parsers(sub) -> None:
    """Registered by the CLI; the studies themselves live in scenarios/study_*.py."""
    try:
        from . import study_commands
    except ImportError:
        return
    study_commands.add_parsers(sub)
