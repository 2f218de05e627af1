"""Fleets of drives: every drive identified and checked as one Dask task, accepted against the
fleet file's limits, and viewed as a fleet (docs/fleet.md).

:mod:`.config` the fleet file · :mod:`.task` one drive's task, its cache key and store ·
:mod:`.stats` acceptance, Mahalanobis outliers, control charts · :mod:`.run` orchestration and
the fleet outputs (the HTML is :mod:`reports.fleet`).

May import: nothing at package level.
"""
