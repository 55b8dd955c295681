"""The command line (``hypercheck``) and the regression runner (``hypercheck test``).

The only code that prints and exits.
"""

from .commands import main, run

__all__ = ["main", "run"]
