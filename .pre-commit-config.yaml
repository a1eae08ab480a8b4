# pre-commit install  -> runs the same checks as .ci/run before each commit, with the venv's own tools
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (mapping, planner)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        files: ^(mapping|planner)/
