"""What every benchmark ends with: the targets, met or not, and the results file written atomically."""

from __future__ import annotations

from pathlib import Path

from mjrisk._io import check_output_file, write_json


def output_file(text: str) -> Path:
    """An argparse ``type`` for a results file: checked when the arguments are parsed, before any measuring."""
    import argparse

    try:
        return check_output_file(text)  # argparse names the flag
    except OSError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def finish(result: dict, out: Path) -> None:
    """Print each target of ``result["targets"]`` and write ``result`` to ``out`` as JSON."""
    for key, t in result["targets"].items():
        print(f"target {key}: {t['target']}, measured {t['measured']}, {'met' if t['met'] else 'NOT met'}")
    write_json(result, out)
    print(f"wrote {out}")
