"""Per-relation training sets: the positive examples the classifiers find in generated structures.

Each relation's set is one compressed ``.npz`` file (``DIR/<relation>.npz``) with arrays

- ``sizes``, ``positions``: (M, K, 3) float32, block sizes [w, l, h] and centroids of each example's
  arguments in argument order (K = the largest arity in the set; padding is zero);
- ``mask``: (M, K) bool, which of the K slots are real blocks;
- ``tiers``: (M, K) int8, for stability patterns 1 = base block, 2 = top block (0 otherwise);
- ``structure``: (M,) int32, the index of the structure the example came from (``structures.jsonl``).

Generation runs in worker processes (or on a Ray cluster) in deterministic batches: a batch's structures
depend only on the seed and the batch number, so any worker count gives the same data. While some
relations are short of examples, part of each batch is generated with a focus on them (higher weight for
the missing stability patterns, more floors for grids). Interrupting keeps every finished batch.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import signal
import threading
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.relations import ALL_RELATIONS, GEOMETRIC_RELATIONS, STABILITY_PATTERNS, graph_from_structure
from stackitup_drake.synth.generator import GeneratorConfig, StructureGenerator

# Relations that a generator focus on floors (rows of blocks on the table) produces more of.
_FLOOR_RELATIONS = {n for n, r in GEOMETRIC_RELATIONS.items() if r.kind == "group"} | {"near-along-x", "near-along-y"}


@dataclass
class Example:
    sizes: np.ndarray  # (k, 3)
    positions: np.ndarray  # (k, 3)
    tiers: np.ndarray  # (k,) int8


def examples_from_structure(structure: Structure) -> dict[str, list[Example]]:
    """Every relation instance of the structure, as an example of its relation type."""
    graph = graph_from_structure(structure)
    index = {b.id: k for k, b in enumerate(structure.blocks)}
    size = np.array([b.size for b in structure.blocks])
    pos = np.array([b.position for b in structure.blocks])
    out: dict[str, list[Example]] = {}
    for r in graph.relations:
        rows = [index[a] for a in r.blocks]
        tiers = np.array([1 if a in r.base else 2 if a in r.top else 0 for a in r.blocks], dtype=np.int8)
        out.setdefault(r.type, []).append(Example(size[rows], pos[rows], tiers))
    return out


@dataclass
class RelationDataset:
    """The examples of one relation, padded to a common arity."""

    relation: str
    sizes: np.ndarray
    positions: np.ndarray
    mask: np.ndarray
    tiers: np.ndarray
    structure: np.ndarray

    def __len__(self) -> int:
        return len(self.sizes)

    @classmethod
    def from_examples(cls, relation: str, examples: list[Example], structure_ids: list[int]) -> RelationDataset:
        k = max((len(e.sizes) for e in examples), default=1)
        m = len(examples)
        sizes = np.zeros((m, k, 3), np.float32)
        positions = np.zeros((m, k, 3), np.float32)
        mask = np.zeros((m, k), bool)
        tiers = np.zeros((m, k), np.int8)
        for i, e in enumerate(examples):
            n = len(e.sizes)
            sizes[i, :n], positions[i, :n], mask[i, :n], tiers[i, :n] = e.sizes, e.positions, True, e.tiers
        return cls(relation, sizes, positions, mask, tiers, np.asarray(structure_ids, np.int32))

    def save(self, path: str | Path) -> None:
        np.savez_compressed(
            path, sizes=self.sizes, positions=self.positions, mask=self.mask, tiers=self.tiers, structure=self.structure
        )

    @classmethod
    def load(cls, path: str | Path) -> RelationDataset:
        path = Path(path)
        with np.load(path) as d:
            return cls(path.stem, d["sizes"], d["positions"], d["mask"], d["tiers"], d["structure"])


def load_datasets(directory: str | Path, relations: list[str] | None = None) -> dict[str, RelationDataset]:
    directory = Path(directory)
    names = relations or [n for n in ALL_RELATIONS if (directory / f"{n}.npz").exists()]
    return {n: RelationDataset.load(directory / f"{n}.npz") for n in names}


# --- generation ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    seed: int
    focus: str | None = None  # a relation this structure should favour


def focus_config(base: GeneratorConfig, focus: str | None) -> GeneratorConfig:
    """The generator settings that make relation ``focus`` more frequent: more, smaller towers, and the
    focused pattern drawn far more often (or floors for the row and grid relations)."""
    cfg = GeneratorConfig(**asdict(base))
    if focus is None:
        return cfg
    cfg.max_towers, cfg.min_blocks = 6, 10
    if focus in STABILITY_PATTERNS:
        cfg.pattern_weights = {focus: 12.0}
    elif focus in _FLOOR_RELATIONS:
        cfg.floor_probability = 0.9
        if focus.startswith("random-split"):
            cfg.floor_mixed = 1.0
            cfg.floor_apart = 1.0 if focus.endswith("sparse") else 0.0
            cfg.neighbour_probability = 0.0  # a floor next to another would merge into one group
    return cfg


def _run_task(args: tuple[dict, dict, Task]) -> dict[str, Any]:
    """Worker: one structure and its examples, as plain data (cheap to send between processes)."""
    library_dict, config_dict, task = args
    library = BlockLibrary.from_dict(library_dict)
    gen = StructureGenerator(library, focus_config(GeneratorConfig(**config_dict), task.focus))
    structure = gen.generate(np.random.default_rng(task.seed))
    examples = {
        name: [(e.sizes.tolist(), e.positions.tolist(), e.tiers.tolist()) for e in exs]
        for name, exs in examples_from_structure(structure).items()
    }
    return {"structure": structure.to_dict(), "examples": examples}


def _run_generate(args: tuple[dict, dict, int]) -> dict:
    library_dict, config_dict, seed = args
    gen = StructureGenerator(BlockLibrary.from_dict(library_dict), GeneratorConfig(**config_dict))
    return gen.generate(np.random.default_rng(seed)).to_dict()


def generate_structures(
    library: BlockLibrary,
    n: int,
    seed: int = 0,
    workers: int = 2,
    ray_address: str | None = None,
    config: GeneratorConfig | None = None,
) -> list[Structure]:
    """``n`` verified-stable structures, generated in parallel; the same for any worker count."""
    seeds = np.random.default_rng(seed).integers(2**62, size=n)
    payload = [(library.to_dict(), asdict(config or GeneratorConfig()), int(s)) for s in seeds]
    runner = _ray_map(ray_address, _run_generate) if ray_address else _local_map(workers)
    try:
        return [Structure.from_dict(d) for d in runner(_run_generate, payload)]
    finally:
        pool = getattr(runner, "pool", None)
        if pool is not None:
            pool.terminate()


def _batch_tasks(seed: int, batch: int, size: int, counts: dict[str, int], target: int) -> list[Task]:
    """One task in four plain, the others focused on relations below ``target`` in proportion to their
    shortfall (deterministic in the seed and batch number)."""
    rng = np.random.default_rng([seed, batch])
    short = {n: target - c for n, c in counts.items() if c < target}
    tasks = []
    for k in range(size):
        focus = None
        if short and k % 4 != 0:
            names = sorted(short)
            w = np.array([short[n] for n in names], float)
            focus = str(rng.choice(names, p=w / w.sum()))
        tasks.append(Task(int(rng.integers(2**62)), focus))
    return tasks


@dataclass
class BuildReport:
    structures: int
    counts: dict[str, int]
    seconds: float
    interrupted: bool = False
    files: list[str] = field(default_factory=list)


def _local_map(workers: int) -> Callable[[Callable, list], Iterator]:
    if workers <= 1:
        return lambda fn, items: map(fn, items)
    pool = mp.get_context("spawn").Pool(workers)

    def run(fn, items):
        return pool.imap(fn, items, chunksize=4)

    run.pool = pool  # type: ignore[attr-defined]
    return run


def _ray_map(address: str, task: Callable = _run_task) -> Callable[[Callable, list], Iterator]:
    try:
        import ray
    except ImportError:
        from stackitup_drake.errors import StackitupError

        raise StackitupError("Ray is not installed: pip install 'stackitup-drake[ray]'") from None
    if not ray.is_initialized():
        ray.init(address=address, ignore_reinit_error=True, log_to_driver=False)
    remote = ray.remote(task)

    def run(fn, items):
        refs = [remote.remote(item) for item in items]
        for ref in refs:  # in order, so results do not depend on scheduling
            yield ray.get(ref)

    return run


def build_datasets(
    library: BlockLibrary,
    out_dir: str | Path,
    min_per_relation: int = 5000,
    seed: int = 0,
    workers: int = 2,
    ray_address: str | None = None,
    batch_size: int = 200,
    max_structures: int = 200_000,
    config: GeneratorConfig | None = None,
    progress: bool = True,
) -> BuildReport:
    """Generate structures until every relation has ``min_per_relation`` examples; write the datasets."""
    import time

    from tqdm import tqdm

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    config = config or GeneratorConfig()
    examples: dict[str, list[Example]] = {n: [] for n in ALL_RELATIONS}
    sources: dict[str, list[int]] = {n: [] for n in ALL_RELATIONS}
    structures: list[dict] = []
    runner = _ray_map(ray_address) if ray_address else _local_map(workers)
    start = time.perf_counter()
    interrupted = False
    bar = tqdm(total=len(ALL_RELATIONS), desc="relations at target", unit="rel", disable=not progress)
    previous_term = _interrupt_on_sigterm()
    try:
        batch = 0
        while len(structures) < max_structures:
            counts = {n: len(v) for n, v in examples.items()}
            if min(counts.values()) >= min_per_relation:
                break
            tasks = _batch_tasks(seed, batch, batch_size, counts, min_per_relation)
            payload = [(library.to_dict(), asdict(config), t) for t in tasks]
            done_batch = []
            for result in runner(_run_task, payload):
                done_batch.append(result)
            for result in done_batch:  # a batch counts only once complete: interrupted batches are dropped
                sid = len(structures)
                structures.append(result["structure"])
                for name, exs in result["examples"].items():
                    for s, p, t in exs:
                        examples[name].append(Example(np.array(s), np.array(p), np.array(t, np.int8)))
                        sources[name].append(sid)
            batch += 1
            at_target = sum(len(v) >= min_per_relation for v in examples.values())
            bar.n = at_target
            bar.set_postfix(structures=len(structures), rarest=min(len(v) for v in examples.values()))
            bar.refresh()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        pool = getattr(runner, "pool", None)
        if pool is not None:
            pool.terminate()
        if previous_term is not None:
            signal.signal(signal.SIGTERM, previous_term)
    files = _write(out_dir, examples, sources, structures, library, seed)
    return BuildReport(
        structures=len(structures),
        counts={n: len(v) for n, v in examples.items()},
        seconds=time.perf_counter() - start,
        interrupted=interrupted,
        files=files,
    )


def _interrupt_on_sigterm():
    """Treat SIGTERM like Ctrl-C (keep the finished batches); returns the previous handler."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, handler)


def _write(out_dir: Path, examples, sources, structures, library: BlockLibrary, seed: int) -> list[str]:
    from stackitup_drake.io import write_json_atomic

    files = []
    for name, exs in examples.items():
        if not exs:
            continue
        path = out_dir / f"{name}.npz"
        tmp = out_dir / f".{name}.tmp.npz"
        RelationDataset.from_examples(name, exs, sources[name]).save(tmp)
        tmp.replace(path)
        files.append(str(path))
    tmp = out_dir / ".structures.jsonl.tmp"
    with tmp.open("w") as f:
        for s in structures:
            f.write(json.dumps(s) + "\n")
    tmp.replace(out_dir / "structures.jsonl")
    write_json_atomic(
        out_dir / "manifest.json",
        {"library": library.to_dict(), "seed": seed, "structures": len(structures),
         "counts": {n: len(v) for n, v in examples.items()}},
    )
    return files
