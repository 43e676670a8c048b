"""Evaluation as a library: closed-loop runs of controllers over scenarios and seeds (:mod:`.runner`).

``evaluate.py`` is the command line over this package."""
