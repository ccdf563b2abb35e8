# The checks .ci/run makes besides the tests, run by `pre-commit install` before each commit. They use the
# project's venv (the README's test command makes it), so the hooks check with the same ruff, mypy and
# configuration (pyproject.toml) as CI.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check
        language: system
        types: [python]
      - id: mypy
        name: mypy (bus, vehicle, controller; pyproject [tool.mypy])
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
