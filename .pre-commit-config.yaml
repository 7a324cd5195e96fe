repos:
  - repo: local
    hooks:
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format
        language: system
        types: [python]
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --fix
        language: system
        types: [python]
      - id: mypy
        name: mypy (strict, squeal_model service fmu)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        files: ^(squeal_model|service|fmu)/
