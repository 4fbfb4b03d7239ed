"""scikit-learn's parameter protocol, once for every causalnav estimator.

``sklearn.base.BaseEstimator`` is not inherited: importing it costs about a second, and
``import causalnav`` stays light. ``sklearn.base.clone`` works with these methods.
"""

from __future__ import annotations

from .exceptions import ConfigError


class ParamsMixin:
    """``get_params`` / ``set_params`` over the names in ``_param_names`` (the ``__init__``
    keyword arguments, stored unchanged as attributes of the same name)."""

    _param_names: tuple[str, ...] = ()

    def get_params(self, deep: bool = True) -> dict:
        return {name: getattr(self, name) for name in self._param_names}

    def set_params(self, **params):
        for key, value in params.items():
            if key not in self._param_names:
                raise ConfigError(
                    f"{type(self).__name__} has no parameter {key!r}; expected "
                    f"one of {', '.join(self._param_names)}."
                )
            setattr(self, key, value)
        return self
