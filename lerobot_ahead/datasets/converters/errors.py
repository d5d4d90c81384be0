"""Exceptions of the corpus converters (one root, one subclass per failure kind).

Paper Appendix A, "Training Protocol" (the pretraining data table): every converter reads a public
corpus in its own on-disk layout, and a wrong path or a renamed column is the usual failure. Each
message names the file, folder or column that is missing, where it was looked for, and the flag that
fixes it. Subclasses also derive from the matching built-in (``FileNotFoundError``, ``ValueError``,
``FileExistsError``) so that callers that only know the built-ins still catch them.
"""

from __future__ import annotations


class CorpusConversionError(Exception):
    """Root of every error raised by :mod:`lerobot_ahead.datasets.converters`."""


class MissingInputError(CorpusConversionError, FileNotFoundError):
    """A file or folder the source layout requires is not there (the message lists the paths tried)."""


class MissingColumnError(CorpusConversionError, ValueError):
    """An annotation file lacks a column (CSV) or field (JSON) the converter reads."""


class InvalidSourceError(CorpusConversionError, ValueError):
    """The input is there but unusable: wrong format version, no matching camera, bad frame rate, ..."""


class EpisodeReadError(CorpusConversionError, RuntimeError):
    """One episode (clip, action segment, trajectory) cannot be read; the message names it."""


class OutputExistsError(CorpusConversionError, FileExistsError):
    """The output folder exists; a conversion never writes into an existing dataset."""


class StagingMismatchError(CorpusConversionError, ValueError):
    """The staging folder of an interrupted run was made with other settings, so it cannot be resumed."""
