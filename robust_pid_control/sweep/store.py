"""A sweep's output directory: the spec it runs (and its hash), one Parquet part per finished
chunk, and ``results.parquet`` merged from the parts once all are there.

    DIR/sweep.json               {"spec": ..., "spec_hash": ..., "scenarios": N, "chunks": K}
    DIR/parts/chunk-000012.parquet   rows of chunk 12 (written to a temporary name, then renamed)
    DIR/results.parquet          every row, by scenario id (streamed part by part: bounded memory)

A part exists only once its chunk has finished, so a killed run loses at most its running chunks
and the same command resumes; a different spec in the same directory is refused.
"""

import json
import math
import os
from pathlib import Path

from robust_pid_control.sweep.rows import columns
from robust_pid_control.sweep.spec import SpecError, scenario_count, spec_hash

PYARROW_MISSING = ("sweep results are Parquet files: the Python package pyarrow is needed "
                   "(pip install pyarrow, or pip install 'robust_pid_control[sweep]')")


def pyarrow_modules():
    """(pyarrow, pyarrow.parquet), or ImportError with one line saying how to install them."""
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError as error:
        raise ImportError(f"{PYARROW_MISSING} ({error})") from None
    return pyarrow, pyarrow.parquet


def schema(spec):
    pa, _ = pyarrow_modules()
    types = {int: pa.int64(), float: pa.float64(), bool: pa.bool_(), str: pa.string()}
    return pa.schema([(name, types[kind]) for name, kind in columns(spec)])


class SweepStore:
    def __init__(self, directory, spec):
        self.directory, self.spec = Path(directory), spec
        self.parts = self.directory / "parts"
        self.results = self.directory / "results.parquet"
        self.scenarios = scenario_count(spec)
        self.chunks = math.ceil(self.scenarios / spec["chunk_size"])

    def open(self):
        """Create the directory, or check that it holds a run of this very spec (SpecError if not)."""
        manifest = self.directory / "sweep.json"
        digest = spec_hash(self.spec)
        if manifest.exists():
            try:
                previous = json.loads(manifest.read_text())
            except (OSError, ValueError) as error:
                raise SpecError(f"{manifest} is unreadable ({error}); use another --output") from None
            if previous.get("spec_hash") != digest:
                raise SpecError(f"{self.directory} holds a sweep of another spec (hash "
                                f"{previous.get('spec_hash', '?')[:12]}, this spec {digest[:12]}): the spec changed "
                                "since that run; restore it to resume, or choose another --output")
        elif self.directory.exists() and any(self.directory.iterdir()):
            raise SpecError(f"--output {self.directory} exists and is not a sweep directory; "
                            "choose an empty or new one")
        self.parts.mkdir(parents=True, exist_ok=True)
        if not manifest.exists():
            document = {"spec": self.spec, "spec_hash": digest, "scenarios": self.scenarios, "chunks": self.chunks}
            _write_atomically(manifest, json.dumps(document, indent=1).encode())
        return self

    def part(self, index):
        return self.parts / f"chunk-{index:06d}.parquet"

    def done(self):
        """Indexes of the chunks whose part exists."""
        return {int(p.stem.split("-")[1]) for p in self.parts.glob("chunk-*.parquet")}

    def chunk_ids(self, index):
        size = self.spec["chunk_size"]
        return range(index * size, min((index + 1) * size, self.scenarios))

    def write_part(self, index, rows):
        """Save a finished chunk's rows ({column: list})."""
        pa, pq = pyarrow_modules()
        table = pa.Table.from_pydict(rows, schema=schema(self.spec))
        temporary = self.part(index).with_suffix(".tmp")
        pq.write_table(table, temporary)
        os.replace(temporary, self.part(index))

    def merge(self):
        """results.parquet from all parts, in chunk (= scenario id) order, one part in memory at a time."""
        _, pq = pyarrow_modules()
        temporary = self.results.with_suffix(".tmp")
        with pq.ParquetWriter(temporary, schema(self.spec)) as writer:
            for index in range(self.chunks):
                writer.write_table(pq.read_table(self.part(index)))
        os.replace(temporary, self.results)
        return self.results


def _write_atomically(path, data):
    temporary = path.with_suffix(".tmp")
    temporary.write_bytes(data)
    os.replace(temporary, path)


def load_manifest(directory):
    """The normalized spec a sweep directory was run with (ValueError naming the directory if none)."""
    manifest = Path(directory) / "sweep.json"
    try:
        return json.loads(manifest.read_text())["spec"]
    except (OSError, ValueError, KeyError):
        raise ValueError(f"{directory}: not a sweep output directory (no readable sweep.json)") from None
