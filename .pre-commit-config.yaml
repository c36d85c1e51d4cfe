# The same checks as .ci/run's lint stage (issue 17), run before each commit:
#   pip install pre-commit && pre-commit install
# Every hook is a local command (language: system): run it from a shell where the project's
# virtualenv is active (ruff and mypy on PATH; mypy comes with the test extra) and a Rust toolchain
# with rustfmt and clippy is on PATH. `pre-commit run --all-files` checks the whole tree.
repos:
  - repo: local
    hooks:
      - id: cargo-fmt
        name: "cargo fmt --check"
        entry: cargo fmt --all -- --check
        language: system
        files: '\.rs$'
        pass_filenames: false
      - id: cargo-clippy
        name: "cargo clippy (warnings are errors)"
        entry: cargo clippy --all-targets -- -D warnings
        language: system
        files: '(\.rs|^Cargo\.toml|^Cargo\.lock)$'
        pass_filenames: false
      - id: check-layers
        name: "layer check (no upward crate:: reference in src/)"
        entry: python3 tools/check_layers.py
        language: system
        files: '(^src/.*\.rs|^tools/check_layers\.py)$'
        pass_filenames: false
      - id: ruff-check
        name: "ruff check"
        entry: ruff check
        language: system
        types_or: [python, pyi]
        files: '^(python|tests|benchmarks|examples)/'
      - id: ruff-format
        name: "ruff format --check"
        entry: ruff format --check
        language: system
        types_or: [python, pyi]
        files: '^(python|tests|benchmarks|examples)/'
      - id: mypy
        name: "mypy python/lbspline_rs"
        entry: mypy python/lbspline_rs
        language: system
        files: '(^python/.*\.pyi?|^pyproject\.toml)$'
        pass_filenames: false
