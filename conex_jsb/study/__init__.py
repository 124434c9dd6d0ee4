"""Parameter and Monte Carlo studies: study files, local / Dask runners, metrics, Parquet results, envelopes."""

__all__ = ["Study", "StudyError", "load_study", "parse_study"]


def __getattr__(name: str):
    # imported on use: registering the ``study`` subcommand (conex_jsb.study.cli) does not parse study files
    if name in __all__:
        from . import spec
        return getattr(spec, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
