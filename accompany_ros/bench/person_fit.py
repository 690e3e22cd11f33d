"""``accompany bench person-model``: the person model of evaluate/person_model.py fitted
from whole ETH/UCY files, per file and pooled (docs/person-model.md), with the project's
standing / walking thresholds (``sim.person.STANDING``, ``WALKING``)."""

from __future__ import annotations

import argparse
import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from accompany_ros.core.params import config_dir
from accompany_ros.evaluate import person_model as model
from accompany_ros.sim.person import STANDING, WALKING, read_tracks

#: the shared data folder next to the project checkout (as bench walks)
DEFAULT_FOLDER = config_dir().parent.parent / "shared" / "data" / "pedestrians"
DEFAULT_FILES = ("biwi_hotel.txt", "crowds_zara01.txt", "crowds_zara03.txt", "students001.txt")


def read_scenes(files: Sequence[Path]) -> dict[str, model.Tracks]:
    """Every track of each file, by file name."""
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise model.PersonDataError(f"pedestrian file(s) not found: {', '.join(missing)}")
    with warnings.catch_warnings():  # an empty file: numpy warns, read_tracks raises the one-line error
        warnings.simplefilter("ignore", UserWarning)
        return {f.name: read_tracks(f) for f in files}


def person_model_files(files: Sequence[Path], window: int = model.WINDOW, sensitivity: bool = False) -> dict[str, Any]:
    cfg = model.Settings(standing=STANDING, walking=WALKING, window=window)
    return model.person_model(read_scenes(files), cfg, sensitivity)


def add_person_model_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--files", nargs="+", type=Path,
                        help=f"ETH/UCY 'frame id x y' files (default: {', '.join(DEFAULT_FILES)} in {DEFAULT_FOLDER})")
    parser.add_argument("--window", type=int, default=model.WINDOW,
                        help=f"Savitzky-Golay window in samples, odd (default {model.WINDOW}: 1.6 s at 2.5 Hz)")
    parser.add_argument("--sensitivity", action="store_true",
                        help=f"also the pooled recommended set with windows {model.SENSITIVITY_WINDOWS} "
                             f"and facing chords {model.SENSITIVITY_CHORDS} m")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run_person_model)


def run_person_model(args: argparse.Namespace) -> int:
    files = args.files or [DEFAULT_FOLDER / f for f in DEFAULT_FILES]
    res = person_model_files(files, args.window, args.sensitivity)
    print(json.dumps(res) if args.json else model.format_person_model(res))
    return 0
