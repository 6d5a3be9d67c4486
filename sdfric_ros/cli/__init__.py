"""The ``sdfric`` command line: :mod:`.main` (parser, exit codes) and one module per command group.

Nothing in the package imports this subpackage (the import rules are tested).
"""
