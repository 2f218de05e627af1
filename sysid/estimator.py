"""The shared estimator base, in the scikit-learn style.

An estimator stores its settings in ``__init__`` (keyword-only, nothing computed), learns in
``fit(data) -> self`` and keeps what it learned in attributes whose names end in ``_``
(``result_``, ``results_``, ``plateaus_``, ...). :func:`check_is_fitted` is THE test for "was fit
called": before ``fit`` it raises :class:`sysid.errors.NotFittedError` naming the estimator and
saying to call fit first; reading any ``*_`` attribute before ``fit`` raises the same error.
``to_result()`` returns the estimator's result object (a :class:`sysid.results.FitResult` or a
typed result record), the one thing the pipeline stores.

Imports only :mod:`sysid.errors`.
"""

from __future__ import annotations

from typing import Any

from sysid.errors import NotFittedError

__all__ = ["Estimator", "check_is_fitted"]


def _learned(estimator: Any) -> list[str]:
    return [k for k in vars(estimator) if k.endswith("_") and not k.startswith("__")]


def check_is_fitted(estimator: Any, attributes: str | tuple[str, ...] | None = None) -> None:
    """Raise :class:`NotFittedError` unless ``fit`` has set the learned attributes.

    ``attributes``: the learned attribute(s) that must exist (default: any ``*_`` attribute).
    """
    name = type(estimator).__name__
    if attributes is None:
        fitted = bool(_learned(estimator))
    else:
        names = (attributes,) if isinstance(attributes, str) else attributes
        fitted = all(n in vars(estimator) for n in names)
    if not fitted:
        raise NotFittedError(f"this {name} is not fitted yet; call {name}.fit(...) with the "
                             "data first")


class Estimator:
    """Base of the sysid estimators: ``fit`` → learned ``*_`` attributes → ``to_result()``."""

    def fit(self, *args: Any, **kwargs: Any) -> Estimator:  # pragma: no cover - overridden
        raise NotImplementedError

    def to_result(self) -> Any:  # pragma: no cover - overridden
        """The estimator's result object."""
        raise NotImplementedError

    def __getattr__(self, name: str) -> Any:
        # only called when normal lookup fails: a learned attribute read before fit
        if name.endswith("_") and not name.startswith("__"):
            cls = type(self).__name__
            raise NotFittedError(f"{cls}.{name} is set by fit; this {cls} is not fitted yet, "
                                 f"call {cls}.fit(...) with the data first")
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
