"""The tests, a package: helpers beside them are imported as ``tests.<folder>.<module>``
(``pythonpath = ["."]`` in pyproject.toml puts the repository root on the path)."""
