"""Run a template over many shots on Dask: local worker processes or a running scheduler.

Each shot is one task (plus chunk tasks when its keyed nodes are worth splitting); a
failed shot is reported with its node error and never stops the others; finished shots
(same digest, files present) are skipped unless `force`."""

from __future__ import annotations

import logging
import os
import shutil
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..document import graph_from_document, parse_document, read_document_file
from ..errors import GraphFormatError, NodeGraphError
from ..outputs import refused_output_names, run_lock
from . import manifest as mf
from . import tasks
from .dask_config import lean
from .eviction import DEFAULT_LIMIT
from .packs import worker_registry
from .shots import Shot, parse_sets, read_shots, resolve_overrides
from .store import ResultStore

PRELOAD = "nodegraph.batch.preload"  # imports the node packs when a worker starts


@dataclass
class BatchOptions:
    template: Path
    shots: Path
    out: Path = Path("out")
    sets: list[str] = field(default_factory=list)
    workers: int = 2
    scheduler: str | None = None
    force: bool = False
    packs: list[str] = field(default_factory=list)
    store: Path | None = None  # shared result store; default OUT/.rotograph-cache
    use_store: bool = True
    store_limit: int | None = DEFAULT_LIMIT  # size cap of the store, LRU eviction; None: none
    chunking: bool = True
    chunk_min_keys: int = 8  # fewer keys per chunk than this is not worth a task
    # split only when more CPU seconds than this would move to other workers (tasks.py)
    chunk_min_gain: float = tasks.MIN_SPLIT_GAIN_S
    progress: bool | None = None  # False: quiet; else a bar on a terminal, lines elsewhere


@dataclass
class ShotOutcome:
    name: str
    status: str  # done | failed | skipped
    seconds: float = 0.0
    files: list[str] = field(default_factory=list)
    errors: list[dict[str, str]] = field(default_factory=list)
    result: dict[str, Any] = field(default_factory=dict)
    # a failed shot's folder still holding an earlier run's files (`_kept_files`)
    kept: dict[str, Any] | None = None


@dataclass
class BatchReport:
    outcomes: list[ShotOutcome]
    seconds: float
    manifest: Path
    store: dict[str, int] = field(default_factory=dict)  # entries, bytes, evicted after it
    notes: list[str] = field(default_factory=list)  # how the shots were read (decimal commas)

    @property
    def failed(self) -> list[ShotOutcome]:
        return [o for o in self.outcomes if o.status == "failed"]

    def outcome(self, name: str) -> ShotOutcome:
        return next(o for o in self.outcomes if o.name == name)


def start_client(workers: int, scheduler: str | None) -> tuple[Any, Any]:
    """(client, cluster or None): connect to `scheduler`, or start N local worker processes."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    # Processes, one thread each: node code holds the GIL, threads would take turns.
    # No dashboard, so none of its diagnostics either (dask_config: they cost CPU). The
    # scheduler's small HTTP server (health checks) still starts: on a free port, not on
    # 8787, where a second batch on the machine warned the user that it was taken.
    with lean():
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR,
                               preload=[PRELOAD], scheduler_kwargs={"dashboard_address": ":0"})
    return Client(cluster), cluster


def _config(opts: BatchOptions, out: Path) -> dict[str, Any]:
    store = (opts.store or out / ".rotograph-cache").resolve() if opts.use_store else None
    # Pack modules are found where the runner found them (the current folder included).
    sys_path = [str(Path.cwd())] + [p for p in sys.path if p and Path(p).is_dir()]
    return {"packs": list(opts.packs), "sys_path": sys_path if opts.packs else [],
            "store": str(store) if store else None, "store_max_bytes": opts.store_limit}


def prepare(opts: BatchOptions, out: Path, manifest: dict[str, Any], shots: list[Shot],
            notes: list[str] | None = None
            ) -> tuple[list[dict[str, Any]], list[ShotOutcome], dict[str, str]]:
    """(payloads to run, outcomes already known: skipped or bad overrides, digests)."""
    cfg = _config(opts, out)
    reg = worker_registry(cfg["packs"], cfg["sys_path"])
    data = read_document_file(opts.template)
    doc = parse_document(data, str(opts.template))
    try:
        text = data.decode("utf-8")  # what the shots' tasks parse again
    except UnicodeDecodeError:
        raise GraphFormatError(f"{opts.template}: not UTF-8 (save it as UTF-8)") from None
    base = opts.template.parent.resolve()
    template = graph_from_document(doc, base, reg)
    common = parse_sets(opts.sets)
    payloads, known, digests = [], [], {}
    for shot in shots:
        try:
            overrides = resolve_overrides(template, shot, common, notes)
            g = graph_from_document(doc, base, reg)
            tasks.apply_overrides(g, overrides)
        except NodeGraphError as exc:
            known.append(ShotOutcome(shot.name, "failed",
                                     errors=[{"node": "", "message": str(exc)}]))
            continue
        refused = output_problems(g)
        if refused:  # said now, not after the shot's solve
            known.append(ShotOutcome(shot.name, "failed", errors=[
                {"node": nid, "message": f"{why} (a batch writes each shot into its own "
                                         "folder)"} for nid, why in refused]))
            continue
        digest = digests[shot.name] = mf.shot_digest(g, cfg["packs"])
        entry = manifest["shots"].get(shot.name)
        if not opts.force and mf.is_finished(entry, digest, out):
            known.append(ShotOutcome(shot.name, "skipped", files=list(entry["files"])))
            continue
        payloads.append(_payload(opts, shot, text, base, overrides, out, cfg))
    return payloads, known, digests


def output_problems(g: Any) -> list[tuple[str, str]]:
    """(node, why) for each output name of a shot that its writer would refuse once it
    ran (`outputs.refused_output_names`; a batch has no --allow-outside)."""
    return [(nid, why) for nid, _, _, why in refused_output_names(g.nodes)]


def _payload(opts: BatchOptions, shot: Shot, text: str, base: Path, overrides: dict[str, Any],
             out: Path, cfg: dict[str, Any]) -> dict[str, Any]:
    return {"shot": shot.name, "template": str(opts.template), "document": text,
            "base_dir": str(base), "overrides": overrides, "out_dir": str(out / shot.name),
            "config": cfg}


def run_batch(opts: BatchOptions, client: Any = None) -> BatchReport:
    """Run the batch, holding `opts.out` as `rotograph run` does (nodegraph.outputs'
    run lock): a second batch or run into the same folder is refused, naming this one."""
    out = opts.out.resolve()
    with run_lock(out):
        return _run_batch(opts, out, client)


def _run_batch(opts: BatchOptions, out: Path, client: Any) -> BatchReport:
    t0 = time.perf_counter()
    manifest = mf.load_manifest(out)
    manifest["template"] = str(opts.template.resolve())
    shots = read_shots(opts.shots)
    notes: list[str] = []
    payloads, outcomes, digests = prepare(opts, out, manifest, shots, notes)
    for o in outcomes:
        if o.status == "failed":
            _record(manifest, o, digests.get(o.name), out)
    own_cluster = None
    if payloads:
        if client is None:
            client, own_cluster = start_client(opts.workers, opts.scheduler)
        try:
            outcomes += _run(client, opts, payloads, manifest, digests, out)
        finally:
            if own_cluster is not None:
                client.close()
                own_cluster.close()
    tidy_staging(out, [s.name for s in shots])
    mf.save_manifest(out, manifest)
    order = {s.name: i for i, s in enumerate(shots)}
    outcomes.sort(key=lambda o: order.get(o.name, len(order)))
    store = _config(opts, out)["store"]
    usage = ResultStore(store, max_bytes=opts.store_limit).evict() if store else {}
    return BatchReport(outcomes, time.perf_counter() - t0, out / mf.NAME, usage, notes)


def _run(client: Any, opts: BatchOptions, payloads: list[dict[str, Any]],
         manifest: dict[str, Any], digests: dict[str, str], out: Path) -> list[ShotOutcome]:
    from distributed import as_completed

    n_threads = max(1, sum(client.nthreads().values()))
    if opts.chunking and opts.use_store and n_threads > 1:
        # At most one chunk per thread; the shot's task splits only onto idle threads.
        for p in payloads:
            p["chunking"] = {"chunks": n_threads, "min_keys": opts.chunk_min_keys,
                             "min_gain": opts.chunk_min_gain}
    progress = _Progress(opts, len(payloads))
    by_future: dict[Any, dict[str, Any]] = {}
    pending = as_completed()
    for p in payloads:
        fut = client.submit(tasks.run_shot, p, key=_key("shot", p), pure=False)
        by_future[fut] = p
        pending.add(fut)
    outcomes = []
    try:
        for fut in pending:
            p = by_future.pop(fut)
            res = _result(fut, p)
            # The task's own time (its chunks included), not its wait in the queue.
            o = ShotOutcome(p["shot"], res["status"], float(res.get("seconds", 0.0)),
                            mf.relative_files(res.get("files", []), out),
                            res.get("errors", []), res)
            outcomes.append(o)
            _record(manifest, o, digests.get(o.name), out)
            mf.save_manifest(out, manifest)  # resumable even if the batch is killed midway
            progress.update(o)
    finally:
        progress.close()
    return outcomes


def tidy_staging(out: Path, names: list[str]) -> None:
    """Remove what tasks killed mid-write left (`.SHOT.partial-*` folders); a previous
    output set aside by a publish that was cut off (`.SHOT.old-*/shot`) goes back in place
    when the shot has none, so a lost worker never costs a shot its last good files.
    Safe only while this batch holds the folder's lock and all its tasks are over."""
    for name in names:
        for old in sorted(out.glob(f".{name}.old-*")):
            if not (out / name).exists() and (old / "shot").is_dir():
                os.rename(old / "shot", out / name)
            shutil.rmtree(old, ignore_errors=True)
        for partial in out.glob(f".{name}.partial-*"):
            shutil.rmtree(partial, ignore_errors=True)


def _key(kind: str, p: dict[str, Any]) -> str:
    return f"rotograph-{kind}-{p['shot']}-{uuid.uuid4().hex[:8]}"


def _result(fut: Any, p: dict[str, Any]) -> dict[str, Any]:
    """The task's result; a task that died (worker lost, import error) fails its shot only."""
    try:
        return fut.result()
    except Exception as exc:
        return {"shot": p["shot"], "status": "failed", "seconds": 0.0, "files": [],
                "errors": [{"node": "", "message": f"task failed: {type(exc).__name__}: {exc}"}]}


class _Progress:
    """Batch progress on stderr: a tqdm bar on a terminal, else one line per finished shot
    (farm logs); nothing with progress=False."""

    def __init__(self, opts: BatchOptions, total: int):
        self.total, self.done, self.failed = total, 0, 0
        self.t0 = time.perf_counter()
        tty = sys.stderr.isatty()
        self.enabled = opts.progress is not False
        self.bar = None
        if self.enabled and tty:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="shot", desc="shots", file=sys.stderr)

    def update(self, o: ShotOutcome) -> None:
        self.done += o.status == "done"
        self.failed += o.status == "failed"
        if self.bar is not None:
            self.bar.set_postfix_str(f"done {self.done}, failed {self.failed}")
            self.bar.update(1)
        elif self.enabled:
            n = self.done + self.failed
            elapsed = time.perf_counter() - self.t0
            eta = elapsed / n * (self.total - n)
            print(f"[{n}/{self.total}] {o.name} {o.status} in {o.seconds:.1f} s; "
                  f"{self.done} done, {self.failed} failed; ETA {eta:.0f} s", file=sys.stderr,
                  flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _record(manifest: dict[str, Any], o: ShotOutcome, digest: str | None, out: Path) -> None:
    entry = {
        "status": o.status, "digest": digest, "files": o.files, "seconds": round(o.seconds, 4),
        "errors": [{"node": e.get("node", ""), "message": e.get("message", "")}
                   for e in o.errors],
        "warnings": o.result.get("warnings", {}),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    if o.status == "failed":
        o.kept = _kept_files(manifest["shots"].get(o.name), out)
        if o.kept is not None:
            entry["kept"] = o.kept
    manifest["shots"][o.name] = entry


def _kept_files(before: Any, out: Path) -> dict[str, Any] | None:
    """The files of the shot's last finished run that its folder still holds: a failed
    shot publishes nothing, so they stay, and are named as that run's (its digest and
    time), so that nobody takes them for this run's result."""
    if not isinstance(before, dict):
        return None
    prior = before.get("kept") if before.get("status") == "failed" else before
    if not isinstance(prior, dict) or prior.get("status", "done") != "done" \
            or not isinstance(prior.get("files"), list):
        return None
    files = [f for f in prior["files"] if isinstance(f, str) and (out / f).exists()]
    return {"status": "done", "files": files, "digest": prior.get("digest"),
            "finished": prior.get("finished")} if files else None


NOTE_WIDTH = 70  # the table's last column; a longer error is given whole below it


def summary_table(report: BatchReport) -> str:
    rows = [("shot", "status", "seconds", "computed", "cached", "chunks", "files / error")]
    cut: list[str] = []  # errors too long for the table, whole (a path cut short misleads)
    for o in report.outcomes:
        stats = o.result.get("stats", {})
        computed = sum(1 for s in stats.values() if s.get("evals"))
        cached = sum(1 for s in stats.values() if s.get("store_hits"))
        note = (f"{o.errors[0].get('node') or '-'}: {o.errors[0].get('message', '')}"
                if o.errors else ", ".join(Path(f).name for f in o.files))
        if len(note) > NOTE_WIDTH:
            if o.errors:
                cut.append(f"{o.name}: {note}")
            note = note[:NOTE_WIDTH - 1] + "…"
        rows.append((o.name, o.status, f"{o.seconds:.2f}", str(computed) if stats else "",
                     str(cached) if stats else "", str(o.result.get("chunks", "")), note))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=False)) + "  " + r[-1]
             for r in rows]
    n = {s: sum(o.status == s for o in report.outcomes) for s in ("done", "failed", "skipped")}
    lines.append(f"{len(report.outcomes)} shots: {n['done']} done, {n['failed']} failed, "
                 f"{n['skipped']} skipped in {report.seconds:.1f} s; manifest {report.manifest}")
    lines += cut
    for o in report.outcomes:
        if o.kept is not None:
            lines.append(f"{o.name}: failed; its folder still holds the {len(o.kept['files'])} "
                         f"files of its run finished {o.kept['finished']} (manifest: kept)")
    lines += report.notes
    warned = [(o.name, sum(map(len, o.result.get("warnings", {}).values())))
              for o in report.outcomes]
    if any(k for _, k in warned):  # each shot's warnings are in the manifest, by node
        lines.append("warnings: " + ", ".join(f"{s} {k}" for s, k in warned if k)
                     + " (listed by node in the manifest)")
    if report.store:
        st = report.store
        lines.append(f"result store: {st['entries']} entries, {st['bytes'] / 1e6:.1f} MB"
                     + (f" ({st['evicted']} least recently used evicted, "
                        f"{st['freed_bytes'] / 1e6:.1f} MB)" if st["evicted"] else ""))
    return "\n".join(lines)
