"""Loading scenarios whatever the format: the format is chosen from the file's content.

- TFRecord (WOMD `Scenario` protos): the first 12 bytes are a length and its valid masked CRC32C.
- ScenarioNet pickle: starts with the pickle protocol opcode (0x80).
- GPUDrive/Nocturne JSON: starts with `{` (after whitespace / BOM).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

from .errors import ScenarioError
from .model import Scenario

SCENARIO_SUFFIXES = (".pkl", ".pickle", ".json", ".tfrecord")
"""File names a folder search picks up (plus any name containing `.tfrecord`, as WOMD shards
`training.tfrecord-00000-of-01000` have no suffix); files given explicitly are always read."""

PathsLike = "str | os.PathLike | Iterable[str | os.PathLike]"


def detect_format(path: str | os.PathLike, head: bytes) -> str:
    """'tfrecord', 'scenarionet' or 'gpudrive' from the first bytes, else a ScenarioError."""
    from .tfrecord import looks_like_tfrecord

    if not head:
        raise ScenarioError(str(path), "file", "empty file")
    if looks_like_tfrecord(head):
        return "tfrecord"
    if head[:1] == b"\x80":
        return "scenarionet"
    if head.lstrip(b"\xef\xbb\xbf \t\r\n")[:1] == b"{":
        return "gpudrive"
    raise ScenarioError(str(path), "file", "unknown format (not a pickle, GPUDrive JSON or TFRecord)")


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except IsADirectoryError:
        raise ScenarioError(str(path), "file", "is a folder (use load_all or iter_scenarios)") from None
    except OSError as e:
        raise ScenarioError(str(path), "file", f"cannot read ({e.strerror or e})") from None


def _load_file(path: Path, validate: bool) -> list[Scenario]:
    from .gpudrive import read_gpudrive
    from .scenarionet import read_scenarionet
    from .tfrecord import read_tfrecord_scenarios
    from .validate import validate_scenario

    data = _read_bytes(path)
    fmt = detect_format(path, data[:64])
    try:
        if fmt == "tfrecord":
            scenarios = read_tfrecord_scenarios(path, data)
        elif fmt == "scenarionet":
            scenarios = [read_scenarionet(path, data)]
        else:
            scenarios = [read_gpudrive(path, data)]
    except ScenarioError:
        raise
    except RecursionError:
        raise ScenarioError(str(path), "file", "nesting too deep") from None
    except Exception as e:  # noqa: BLE001 -- last line of defence: bad input must never show a traceback
        raise ScenarioError(str(path), "file", f"unreadable ({type(e).__name__}: {e})") from None
    if validate:
        for s in scenarios:
            validate_scenario(s)
    return scenarios


def load(path: str | os.PathLike, *, validate: bool = True) -> Scenario:
    """One scenario file (any supported format) -> Scenario; refused input raises ScenarioError.

    A TFRecord holding several scenarios is refused here: use `load_all`/`iter_scenarios`."""
    scenarios = _load_file(Path(path), validate)
    if len(scenarios) != 1:
        raise ScenarioError(str(path), "records", f"holds {len(scenarios)} scenarios; use load_all")
    return scenarios[0]


def load_task(task: str) -> Scenario:
    """A driving task named `FILE` (the file's own ego) or `FILE@TRACK` (another logged vehicle of it as the
    ego, as `Scenario.with_ego` and the other-ego checks name them: scenario id `SCENE@TRACK`)."""
    path, at, track = task.rpartition("@")
    if not at or not path:
        return load(task)
    return load(path).with_ego(track)


def _as_paths(paths) -> list[Path]:
    if isinstance(paths, (str, os.PathLike)):
        return [Path(paths)]
    return [Path(p) for p in paths]


def find_scenario_files(paths) -> list[Path]:
    """Files given, plus scenario files under folders (sorted; a ScenarioNet dataset folder's own
    `dataset_summary.pkl` lists its files). Missing paths raise ScenarioError."""
    from .scenarionet import MAPPING_FILE, SUMMARY_FILE, dataset_files

    out: list[Path] = []
    for p in _as_paths(paths):
        if p.is_file():
            out.append(p)
        elif p.is_dir():
            if (p / SUMMARY_FILE).is_file():
                out.extend(dataset_files(p))
                continue
            for root, dirs, files in os.walk(p):
                dirs[:] = sorted(d for d in dirs if not d.startswith("."))
                if root != str(p) and SUMMARY_FILE in files:
                    out.extend(dataset_files(Path(root)))
                    dirs[:] = []
                    continue
                for name in sorted(files):
                    if name.startswith(".") or name in (SUMMARY_FILE, MAPPING_FILE):
                        continue
                    if name.endswith(SCENARIO_SUFFIXES) or ".tfrecord" in name:
                        out.append(Path(root) / name)
        else:
            raise ScenarioError(str(p), "path", "no such file or folder")
    return out


def iter_scenarios(paths, *, validate: bool = True) -> Iterator[tuple[Path, Scenario | ScenarioError]]:
    """Yield `(path, Scenario)` or `(path, ScenarioError)` for every scenario, so a batch goes on
    after a bad file. A TFRecord yields one pair per record."""
    for p in _as_paths(paths):
        try:
            files = find_scenario_files([p])
        except ScenarioError as e:
            yield p, e
            continue
        for f in files:
            try:
                for s in _stream_file(f, validate):
                    yield f, s
            except ScenarioError as e:
                yield f, e
            except Exception as e:  # noqa: BLE001 - a reader's unexpected failure is this file's, not the batch's
                yield f, ScenarioError(str(f), "file", f"unreadable ({type(e).__name__}: {' '.join(str(e).split())})")


def _stream_file(path: Path, validate: bool) -> Iterator[Scenario]:
    """A file's scenarios one at a time; a TFRecord shard is read record by record, never whole."""
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except IsADirectoryError:
        raise ScenarioError(str(path), "file", "is a folder (use load_all or iter_scenarios)") from None
    except OSError as e:
        raise ScenarioError(str(path), "file", f"cannot read ({e.strerror or e})") from None
    if detect_format(path, head) != "tfrecord":
        yield from _load_file(path, validate)
        return
    from .tfrecord import iter_tfrecord_scenarios
    from .validate import validate_scenario

    records = iter_tfrecord_scenarios(path)
    while True:
        try:
            s = next(records)
        except StopIteration:
            return
        except ScenarioError:
            raise
        except RecursionError:
            raise ScenarioError(str(path), "file", "nesting too deep") from None
        except Exception as e:  # noqa: BLE001 -- bad input must never show a traceback
            raise ScenarioError(str(path), "file", f"unreadable ({type(e).__name__}: {e})") from None
        if validate:
            validate_scenario(s)
        yield s


def load_all(paths, *, validate: bool = True) -> list[Scenario]:
    """Every scenario under `paths` (files or folders, TFRecords with many records); the first
    refused input raises its ScenarioError (use `iter_scenarios` to go on past failures)."""
    out = []
    for _, s in iter_scenarios(paths, validate=validate):
        if isinstance(s, ScenarioError):
            raise s
        out.append(s)
    return out
