"""Input checks the command line makes before any work starts: numbers as argparse types
(a bad value is a one-line error naming the flag, exit 2) and output paths that must be
writable before a run spends minutes producing what goes there."""

from __future__ import annotations

import argparse
import math
import os
import pathlib

from mjx_compose.errors import UserError

MAX_SEED = 2**32 - 1  # seeds become a uint32 PRNG key
MAX_SAMPLES = 2**31 - 1  # the sampler indexes samples with int32
MAX_CHUNK = 65536  # a chunk's starts, features and outcomes are held in memory at once


def _number(text: str, kind=float):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected {'a whole number' if kind is int else 'a number'}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def seed(text: str) -> int:
    value = _number(text, int)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed is a whole number from 0 to {MAX_SEED}, "
                                         f"got {text}")
    return value


def positive_int(text: str) -> int:
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of at least 1, got {text}")
    return value


def non_negative_int(text: str) -> int:
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number of at least 0, got {text}")
    return value


def _at_most(limit: int, what: str):
    """A positive whole number of at most `limit`; `what` says why the limit."""
    def check(text: str) -> int:
        value = positive_int(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"at most {limit} {what}, got {text}")
        return value
    return check


sample_count = _at_most(MAX_SAMPLES, "samples (the sampler indexes them with 32-bit integers)")
chunk_size = _at_most(MAX_CHUNK, "samples a chunk (each chunk is held in memory while it runs)")


def finite(text: str) -> float:
    return _number(text)


def non_negative(text: str) -> float:
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative number, got {text}")
    return value


def positive(text: str) -> float:
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def fraction(text: str) -> float:
    value = _number(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number from 0 to 1, got {text}")
    return value


def _nearest_existing(path: pathlib.Path) -> pathlib.Path:
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_creatable(path: pathlib.Path, flag: str) -> None:
    """Every missing folder on the way to `path` can be made, and written into."""
    base = _nearest_existing(path.parent)
    if not base.is_dir():
        raise UserError(f"{flag} {path}: {base} is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot write in {base}")


def output_file(path, flag: str) -> pathlib.Path:
    """A file the command will write: refused unless it can be."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise UserError(f"{flag} {path}: is a folder; give a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise UserError(f"{flag} {path}: exists and cannot be written")
    _check_creatable(path, flag)
    return path


def output_folder(path, flag: str) -> pathlib.Path:
    """A folder the command will write into: refused unless it can be."""
    path = pathlib.Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag} {path}: exists and is not a folder")
    if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot write in this folder")
    _check_creatable(path / "x", flag)
    return path


def input_folder(path, flag: str) -> pathlib.Path:
    path = pathlib.Path(path)
    if not path.is_dir():
        raise UserError(f"{flag} {path}: {'not a folder' if path.exists() else 'no such folder'}")
    return path
