"""Reproductions of the papers' figures; each module has a config, a ``run`` and its pictures."""
