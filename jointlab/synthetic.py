"""Bundled synthetic data sets, generated deterministically from the drive twin."""

from __future__ import annotations

from jointlab.pipeline import NotAvailable


def generate(out, *, progress):
    raise NotAvailable("jointlab datasets generate is not available yet: it needs the drive "
                       "twin (sysid.simulate)")
