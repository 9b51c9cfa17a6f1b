"""``python -m orchestration.cli``: the ``timoshenko-cosim`` command."""

from .main import entry_point

entry_point()
