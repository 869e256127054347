"""Running averages, JSONL + TensorBoard logging and the progress display (DESIGN §5)."""

from __future__ import annotations

import json
import math
from collections import deque
from pathlib import Path

from harc_marl.data.safe_io import write_atomic


class RunningAverage:
    """Mean of the last `window` values (20-episode running averages of DESIGN §5)."""

    def __init__(self, window: int = 20):
        self.values: deque[float] = deque(maxlen=window)

    def add(self, v: float) -> None:
        self.values.append(float(v))

    @property
    def mean(self) -> float:
        return sum(self.values) / len(self.values) if self.values else float("nan")

    def state_dict(self) -> list:
        return list(self.values)

    def load_state_dict(self, values: list) -> None:
        self.values.clear()
        self.values.extend(float(v) for v in values)


class MetricMeans:
    """Means of the learner's metrics between two log lines, each over the iterations that produced it:
    the actors' metrics exist only on the iterations that update the actors (DESIGN §3.4, §5)."""

    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.iterations = 0

    def add(self, metrics: dict) -> None:
        for k, v in metrics.items():
            self.sums[k] = self.sums.get(k, 0.0) + float(v)
            self.counts[k] = self.counts.get(k, 0) + 1
        self.iterations += 1

    def means(self) -> dict[str, float]:
        return {k: v / self.counts[k] for k, v in self.sums.items()}


def expert_episodes(demo_transitions: int, intervened_transitions: int, num_demos: int = 20) -> float:
    """num_demos * (demo + intervened transitions) / demo transitions (DESIGN §5, with num_demos = 20)."""
    if demo_transitions <= 0:
        return float("nan")
    return num_demos * (demo_transitions + intervened_transitions) / demo_transitions


class MetricsLogger:
    """Appends records to metrics.jsonl and mirrors scalars to TensorBoard (if installed)."""

    def __init__(self, run_dir: Path, tensorboard: bool = True):
        self.path = Path(run_dir) / "metrics.jsonl"
        self._file = open(self.path, "a", buffering=1)
        self._tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self._tb = SummaryWriter(str(Path(run_dir) / "tb"))
            except ImportError:  # pragma: no cover - tensorboard is a core dependency
                self._tb = None

    def log(self, kind: str, step: int, values: dict) -> None:
        clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in values.items()}
        self._file.write(json.dumps({"kind": kind, "step": int(step), **clean}) + "\n")
        self.log_tensorboard(kind, step, values)

    def log_tensorboard(self, kind: str, step: int, values: dict) -> None:
        """Mirror one record to TensorBoard only (rebuilding tb/ from metrics.jsonl on resume)."""
        if self._tb is not None:
            for k, v in values.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                    self._tb.add_scalar(f"{kind}/{k}", v, step)

    def flush(self) -> None:
        self._file.flush()
        if self._tb is not None:
            self._tb.flush()

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()


def read_jsonl(path: Path) -> list[dict]:
    """The records of a metrics.jsonl; a torn last line (a run killed mid-write) is dropped, a damaged
    line before it is an error naming the file and the line."""
    path = Path(path)
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    records = []
    for i, line in enumerate(lines):
        try:
            record = json.loads(line)
            if not isinstance(record, dict) or not isinstance(record.get("step"), int):
                raise ValueError("not a metrics record")
        except ValueError as err:
            if i == len(lines) - 1:
                break  # torn by an interruption: the run re-logs it
            raise ValueError(f"{path}: line {i + 1} is not a metrics record ({err}); the log is damaged") from err
        records.append(record)
    return records


def truncate_jsonl(path: Path, max_step: int) -> list[dict]:
    """Drop records logged after `max_step` (a resumed run re-logs them), atomically; returns those kept."""
    path = Path(path)
    if not path.exists():
        return []
    kept = [r for r in read_jsonl(path) if r["step"] <= max_step]
    write_atomic(path, lambda f: f.write("".join(json.dumps(r) + "\n" for r in kept).encode()))
    return kept
