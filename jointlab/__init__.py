"""jointlab: identification and control design of elastic rotary joint drives (the CLI and
the pipeline that orchestrate :mod:`sysid`, :mod:`design` and :mod:`reports`; docs/architecture.md).

May import: nothing at package level (the modules import what their layer allows).
"""
