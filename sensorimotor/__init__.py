"""Plants, SDS control, closed loops, experiments and the ``pda`` command line.

Imports :mod:`pda`; :mod:`pda` never imports this package.
"""

__version__ = "0.1.0"
