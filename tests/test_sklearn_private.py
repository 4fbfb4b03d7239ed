"""scikit-learn's private functions behind the exact k-means (causalnav.model._sklearn):
installed with the signatures they were written for, and a changed one is named."""

from __future__ import annotations

import sklearn

from causalnav.model import _sklearn


def test_the_installed_scikit_learn_has_the_signatures_written_for():
    assert _sklearn.check() == [], "\n".join(_sklearn.check())
    assert sklearn.__version__ == _sklearn.WRITTEN_FOR  # requirements.txt pins it


def test_a_changed_signature_is_named(monkeypatch):
    key = "sklearn.cluster._kmeans:_tolerance"
    monkeypatch.setitem(_sklearn.SIGNATURES, key, "(X, tol, extra)")
    [problem] = _sklearn.check()
    assert "sklearn.cluster._kmeans._tolerance is (X, tol)" in problem
    assert "not (X, tol, extra)" in problem and _sklearn.WRITTEN_FOR in problem
    monkeypatch.setitem(_sklearn.SIGNATURES, "sklearn.cluster._kmeans:_gone", "()")
    assert any("_gone is not usable" in p for p in _sklearn.check())
