#!/usr/bin/env python3
"""Ground-station monitor for a conex-jsb run (same as `conex-jsb monitor`).

    python harness/gcs_monitor.py --listen udpin:127.0.0.1:14550 --mcap received.mcap
"""
import argparse
import sys

from conex_jsb.telemetry.cli import add_monitor_arguments, run_monitor


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_monitor_arguments(ap)
    return run_monitor(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
