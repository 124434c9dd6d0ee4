"""Parameter and Monte Carlo studies: study files, local / Dask runners, metrics, Parquet results, envelopes."""

from .spec import Study, StudyError, load_study, parse_study

__all__ = ["Study", "StudyError", "load_study", "parse_study"]
