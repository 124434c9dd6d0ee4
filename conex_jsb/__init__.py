"""conex-jsb: a slung CONEX container for JSBSim."""
__version__ = "0.1.0"
