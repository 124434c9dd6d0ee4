"""Clearance: the airspeed envelope of a load at a confidence, with the uncertainty carried from where it
comes from (declared distributions, a validation report's fitted effects and their covariance), run as a
study (conex_jsb.study) on the local pool or a Dask cluster."""

__all__ = ["Clearance", "ClearanceError", "load_clearance", "parse_clearance"]


def __getattr__(name: str):
    # imported on use: registering the ``clearance`` subcommand does not read clearance files
    if name in __all__:
        from . import spec
        return getattr(spec, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
