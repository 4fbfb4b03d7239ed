# The checks CI runs (.ci/run), before each commit: `pre-commit install` once, or
# `pre-commit run --all-files` by hand. Every hook is local and runs the tool pinned in
# requirements-dev.txt from the active venv: nothing is downloaded.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (causalnav/, settings in pyproject.toml)
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
      - id: import-linter
        name: lint-imports (the layers, docs/architecture.md)
        entry: lint-imports
        language: system
        pass_filenames: false
        types: [python]
