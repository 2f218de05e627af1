"""System identification for elastic joint drives: logs, drive models, fitters.

Bottom of the dependency graph (with :mod:`sysid.errors` and :mod:`sysid.units`);
never imports matplotlib, :mod:`design`, :mod:`reports` or :mod:`jointlab`.

May import: the standard library only.
"""
