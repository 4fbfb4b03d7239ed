"""causalnav.data.cache: a bundle is validated once; byte-identical input under the same
limits is read back from the cache, anything else is validated again."""

from __future__ import annotations

import shutil

import pytest
from conftest import ROOT

from causalnav import BundleError, load_bundle
from causalnav.data import cache

DEFAULT = ROOT / "assets" / "robot_following_sim"


@pytest.fixture
def bundle_dir(tmp_path, monkeypatch):
    """A copy of the default bundle and an empty cache of its own."""
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    return shutil.copytree(DEFAULT, tmp_path / "bundle")


def _entries(tmp_path):
    return sorted((tmp_path / "cache").glob("episodes-*.arrow"))


def test_a_second_load_reads_the_validated_episodes_back(bundle_dir, tmp_path, monkeypatch):
    first = load_bundle(bundle_dir)
    [entry] = _entries(tmp_path)
    assert first.content_key and entry.name == f"episodes-{first.content_key}.arrow"
    validated = []
    monkeypatch.setattr(
        "causalnav.data.bundle._validate_episodes", lambda *a, **k: validated.append(1)
    )
    second = load_bundle(bundle_dir)
    assert not validated  # not validated again...
    assert second.episodes.equals(first.episodes)  # ...and the same internal form
    assert list(second.episodes.dtypes) == list(first.episodes.dtypes)
    assert second.content_key == first.content_key and second.sample_ids == first.sample_ids


def test_other_bytes_or_a_lowered_limit_are_validated_again(bundle_dir, tmp_path, monkeypatch):
    load_bundle(bundle_dir)
    monkeypatch.setenv("CAUSALNAV_MAX_ROWS", "1000")
    with pytest.raises(BundleError, match="CAUSALNAV_MAX_ROWS"):
        load_bundle(bundle_dir)  # the cached entry was made under other limits
    monkeypatch.delenv("CAUSALNAV_MAX_ROWS")
    meta = bundle_dir / "dataset.yaml"
    text = meta.read_text()
    assert "rating_scale:\n- 1\n- 5\n" in text
    meta.write_text(text.replace("rating_scale:\n- 1\n- 5\n", "rating_scale:\n- 1\n- 4\n"))
    with pytest.raises(BundleError, match="rating"):
        load_bundle(bundle_dir)  # the same table, other metadata: its 5s are out of range


def test_a_damaged_or_misnamed_entry_counts_as_absent(bundle_dir, tmp_path):
    first = load_bundle(bundle_dir)
    [entry] = _entries(tmp_path)
    entry.write_bytes(entry.read_bytes()[: entry.stat().st_size // 2])
    assert cache.load_episodes(first.content_key) is None
    again = load_bundle(bundle_dir)  # validated again, and stored again
    assert again.episodes.equals(first.episodes)
    other = "0" * 64
    entry.rename(entry.with_name(f"episodes-{other}.arrow"))
    assert cache.load_episodes(other) is None  # its stored key is not its name


def test_off_disables_the_cache(bundle_dir, tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, "off")
    load_bundle(bundle_dir)
    assert cache.cache_dir() is None and not (tmp_path / "cache").exists()


def test_derived_values_are_kept_under_the_content_key(bundle_dir, tmp_path):
    from causalnav.search.feasibility import robot_statistics

    bundle = load_bundle(bundle_dir)
    calls = []

    def make():
        calls.append(1)
        return robot_statistics(bundle)

    first = cache.derived(bundle.content_key, "robot_statistics", make)
    again = cache.derived(load_bundle(bundle_dir).content_key, "robot_statistics", make)
    assert calls == [1] and again == first == robot_statistics(bundle)


def test_an_upload_given_as_bytes_is_never_written(bundle_dir, tmp_path):
    import io
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for path in sorted(bundle_dir.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(bundle_dir).as_posix())
    bundle = load_bundle(buf.getvalue(), name="upload.zip")
    assert bundle.content_key is None and not _entries(tmp_path)
    assert load_bundle(bundle_dir).episodes.equals(bundle.episodes)
