"""A sparse knowledge base at scale: fit, write, read, ask and serve.

A synthetic vocabulary of 10^4 actions x 10^5 objects (10^9 pairs) of which
10^7 have evidence, drawn from semkg's own hierarchical model: object
effects ``v_o``, action effects ``u_a``, ``logit mu = c + u_a + v_o``,
each pair's rate ``theta ~ Beta(kappa mu, kappa (1 - mu))`` and its
involved count ``k ~ Binomial(n, theta)`` over ``n`` episodes; which pairs
have evidence follows a skewed popularity of actions and objects (numpy
Generator, seeded).

Every step goes through the public API at its defaults, each in a fresh
child process whose peak resident memory (``VmHWM``) is printed beside its
time:

1. ``numpy bound``: the least any fit must do, one numpy pass over the
   evidence arrays computing each pair's posterior (its prior from the
   generating hyper-parameters, plus the counts) and the Beta masses of the
   three label regions (two ``scipy.special.betainc`` calls per pair);
2. ``fit``: ``KnowledgeBase().fit(pairs)`` (``layout="auto"`` picks the
   sparse layout), then ``write_kb(kb, "kb.nt")``
   (``fit-ask``, not run by default: the fit and the questions below on
   the fitted KB, without writing a file, for a disk without room for it);
3. ``read``: ``read_kb("kb.nt")`` (checked, the default), then
   ``kb.objects_for(action)`` as a page of 20 and whole, and
   ``kb.actions_for`` of three objects, closed and open world (first call
   and the median of five more); ``read-trusted`` the same with
   ``read_kb("kb.nt", trust=True)``, which takes the stored nodes from the
   node index ``write_kb`` wrote beside the file; ``read-copied`` the same
   for a copy of the file (another modification time: the file is hashed
   before its index is used); ``read-text`` the same without the index
   (every node parsed from the N-Triples);
4. ``serve``: ``semkg serve kb.nt --no-store-cache`` started, and the time
   until ``/objects`` first answers (its memory is the server process's);
   ``serve-trusted`` the same with ``--trust``.

Run::

    python benchmarks/bench_sparse.py                 # 10^7 pairs (many minutes)
    python benchmarks/bench_sparse.py --pairs 1e6     # a quick run
    python benchmarks/bench_sparse.py --pairs 1e6 --keep /tmp/sparse
    python benchmarks/bench_sparse.py --pairs 1e6 --keep /tmp/sparse --steps read-trusted,serve

Goals printed against the measured figures: the fit within 10x of the numpy
bound, every step's peak memory under 4 GB, ``actions_for`` in the closed
world under 50 ms, reading the file back under 60 s.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy import special

#: Goals: fit / numpy bound, peak bytes of any step, closed-world seconds, read seconds.
FIT_RATIO_GOAL = 10.0
MEMORY_GOAL = 4e9
CLOSED_WORLD_GOAL = 0.050
READ_GOAL = 60.0

#: The generating hyper-parameters: intercept, spread of the effects, concentration.
INTERCEPT = -3.0
ACTION_SPREAD = 0.7
OBJECT_SPREAD = 1.2
CONCENTRATION = 5.0
#: Label thresholds of the default bayes rule (required >= 0.9 > optional >= 0.3).
REQUIRED, OPTIONAL = 0.9, 0.3
SERVE_TIMEOUT = 3600.0
#: Arrays of the evidence, 8 bytes per pair each: action, object and five counts.
EVIDENCE_ARRAYS = 7


# -- the synthetic evidence -------------------------------------------------


def synthetic_evidence(n_actions: int, n_objects: int, m: int, seed: int) -> dict[str, np.ndarray]:
    """*m* distinct pairs with counts drawn from the hierarchical model."""
    rng = np.random.default_rng(seed)
    action_effect = rng.normal(0.0, ACTION_SPREAD, n_actions)
    object_effect = rng.normal(0.0, OBJECT_SPREAD, n_objects)
    # Popularity: a few actions and objects appear with many partners
    # (Zipf-like weights over a random ranking), most with few.
    action_weight = 1.0 / (1.0 + rng.permutation(n_actions)) ** 0.5
    object_weight = 1.0 / (1.0 + rng.permutation(n_objects)) ** 0.8
    action_weight /= action_weight.sum()
    object_weight /= object_weight.sum()
    keys = np.zeros(0, np.int64)
    while keys.size < m:
        draw = int((m - keys.size) * 1.3) + 16
        a = rng.choice(n_actions, draw, p=action_weight)
        o = rng.choice(n_objects, draw, p=object_weight)
        keys = np.unique(np.concatenate([keys, a.astype(np.int64) * n_objects + o]))
    keys = np.sort(rng.choice(keys, m, replace=False))
    action, obj = keys // n_objects, keys % n_objects
    mean = special.expit(INTERCEPT + action_effect[action] + object_effect[obj])
    theta = rng.beta(CONCENTRATION * mean, CONCENTRATION * (1.0 - mean))
    episodes = rng.geometric(0.3, m).astype(np.int64)
    involved = rng.binomial(episodes, theta).astype(np.int64)
    # Every involvement moved the object; some had it in hand or changed its state.
    return {
        "action": action,
        "object": obj,
        "episodes": episodes,
        "involved": involved,
        "moved": involved.copy(),
        "in_hand": rng.binomial(involved, 0.6).astype(np.int64),
        "state_changed": rng.binomial(involved, 0.15).astype(np.int64),
        "action_effect": action_effect,
        "object_effect": object_effect,
    }


def load_pairs(folder: Path) -> Any:
    """The evidence saved in *folder* as :class:`semkg.pairs.PairCounts`."""
    from semkg.pairs import PairCounts

    data = np.load(folder / "evidence.npz")
    n_actions, n_objects = data["action_effect"].size, data["object_effect"].size
    return PairCounts.from_arrays(
        [f"action {i}" for i in range(n_actions)],
        [f"object {j}" for j in range(n_objects)],
        data["action"],
        data["object"],
        {
            name: data[name]
            for name in ("episodes", "in_hand", "moved", "state_changed", "involved")
        },
    )


# -- measuring ------------------------------------------------------------------


def peak_bytes(pid: int | str = "self") -> int:
    """Peak resident memory (``VmHWM``) of a process (``ru_maxrss`` off Linux)."""
    status = Path(f"/proc/{pid}/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def cpu_seconds(pid: int) -> float:
    """CPU seconds (user + system) a running process has used so far (Linux; else 0)."""
    stat = Path(f"/proc/{pid}/stat")
    if not stat.exists():
        return 0.0
    fields = stat.read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def timed(func: Any) -> tuple[Any, float]:
    start = time.perf_counter()
    result = func()
    return result, time.perf_counter() - start


def repeated(func: Any, times: int = 5) -> tuple[float, float]:
    """Seconds of the first call and the median of *times* more."""
    _, first = timed(func)
    return first, statistics.median(timed(func)[1] for _ in range(times))


# -- the steps, each run in a child process ------------------------------------------


def step_generate(
    folder: Path, n_actions: int, n_objects: int, m: int, seed: int
) -> dict[str, Any]:
    data, seconds = timed(lambda: synthetic_evidence(n_actions, n_objects, m, seed))
    np.savez(folder / "evidence.npz", **data)
    return {"seconds": seconds, "episodes": int(data["episodes"].sum())}


def numpy_bound(data: Any) -> np.ndarray:
    """Each evidence pair's posterior and the Beta masses of the three label regions."""
    mean = special.expit(
        INTERCEPT + data["action_effect"][data["action"]] + data["object_effect"][data["object"]]
    )
    alpha = CONCENTRATION * mean + data["involved"]
    beta = CONCENTRATION * (1.0 - mean) + (data["episodes"] - data["involved"])
    below_optional = special.betainc(alpha, beta, OPTIONAL)
    below_required = special.betainc(alpha, beta, REQUIRED)
    masses = np.stack(
        [1.0 - below_required, below_required - below_optional, below_optional], axis=1
    )
    return np.asarray(masses.argmax(axis=1), np.int8)


def step_bound(folder: Path) -> dict[str, Any]:
    loaded = np.load(folder / "evidence.npz")
    data = {name: loaded[name] for name in loaded.files}
    _, seconds = timed(lambda: numpy_bound(data))
    return {"seconds": seconds, "peak": peak_bytes()}


def step_fit(folder: Path) -> dict[str, Any]:
    from semkg import KnowledgeBase
    from semkg.rdf import write_kb

    pairs, build = timed(lambda: load_pairs(folder))
    kb, fit = timed(lambda: KnowledgeBase().fit(pairs))
    after_fit = peak_bytes()
    path, write = timed(lambda: write_kb(kb, folder / "kb.nt"))
    return {
        "pairs_s": build,
        "fit_s": fit,
        "write_s": write,
        "layout": kb.layout_,
        "stored": len(kb.pair_counts_),
        "after_fit": after_fit,
        "peak": peak_bytes(),
        "file": Path(path).stat().st_size,
    }


def chosen_names(folder: Path) -> tuple[str, list[str]]:
    """An action with many pairs and three objects seen with it."""
    data = np.load(folder / "evidence.npz")
    action = int(np.bincount(data["action"]).argmax())
    objects = data["object"][data["action"] == action]
    episodes = data["episodes"][data["action"] == action]
    top = objects[np.argsort(-episodes, kind="stable")[:3]]
    return f"action {action}", [f"object {j}" for j in top.tolist()]


def ask(kb: Any, folder: Path) -> dict[str, Any]:
    """Time the questions: a page and the whole of objects_for, actions_for open and closed."""
    action, objects = chosen_names(folder)
    page_first, page = repeated(lambda: kb.objects_for(action, limit=20))
    whole_first, whole = repeated(lambda: kb.objects_for(action), times=2)
    closed_first, closed = repeated(lambda: kb.actions_for(objects, closed_world=True))
    open_first, open_world = repeated(lambda: kb.actions_for(objects))
    answer = kb.objects_for(action, limit=20)
    return {
        "layout": kb.layout_,
        "page": (page_first, page),
        "whole": (whole_first, whole),
        "closed": (closed_first, closed),
        "open": (open_first, open_world),
        "label_counts": dict(answer.label_counts or ()),
        "best_closed": kb.actions_for(objects, closed_world=True).best,
    }


def step_read(folder: Path, trust: int = 0) -> dict[str, Any]:
    from semkg.rdf import read_kb

    kb, read = timed(lambda: read_kb(folder / "kb.nt", trust=bool(trust)))
    after_read = peak_bytes()
    return {"read_s": read, "after_read": after_read, **ask(kb, folder), "peak": peak_bytes()}


def step_read_copied(folder: Path) -> dict[str, Any]:
    """A trusted read of a copy of the file (another modification time): the
    node index is used once the file's bytes hash to its recorded digest."""
    path = folder / "kb.nt"
    info = path.stat()
    os.utime(path, ns=(info.st_atime_ns, info.st_mtime_ns + 1))
    try:
        return step_read(folder, trust=1)
    finally:
        os.utime(path, ns=(info.st_atime_ns, info.st_mtime_ns))


def step_read_text(folder: Path) -> dict[str, Any]:
    """A trusted read with the node index set aside: every node parsed from the text."""
    from semkg.rdf._nodeindex import index_path

    index = index_path(folder / "kb.nt")
    aside = index.with_name(index.name + ".aside")
    index.rename(aside)
    try:
        return step_read(folder, trust=1)
    finally:
        aside.rename(index)


def step_fit_ask(folder: Path) -> dict[str, Any]:
    """The fit and the questions on the fitted KB, without a file (where the disk is short)."""
    from semkg import KnowledgeBase

    pairs, build = timed(lambda: load_pairs(folder))
    kb, fit = timed(lambda: KnowledgeBase().fit(pairs))
    after_fit = peak_bytes()
    return {
        "pairs_s": build,
        "fit_s": fit,
        "stored": len(kb.pair_counts_),
        "after_fit": after_fit,
        **ask(kb, folder),
        "peak": peak_bytes(),
    }


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def step_serve(folder: Path, trust: int = 0) -> dict[str, Any]:
    """Start ``semkg serve`` on the file; seconds until /objects first answers."""
    action, _ = chosen_names(folder)
    port = free_port()
    command = [sys.executable, "-m", "semkg", "serve", str(folder / "kb.nt")]
    command += ["--port", str(port), "--no-store-cache", "--workers", "1"]
    command += ["--trust"] if trust else []
    url = f"http://127.0.0.1:{port}/objects?" + urllib.parse.urlencode(
        {"action": action, "limit": 20}
    )
    start = time.perf_counter()
    server = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        while True:
            if server.poll() is not None:
                said = server.stderr.read().decode() if server.stderr is not None else ""
                raise RuntimeError(f"semkg serve stopped: {said[-2000:]}")
            if time.perf_counter() - start > SERVE_TIMEOUT:
                raise RuntimeError("semkg serve gave no answer in time")
            try:
                with urllib.request.urlopen(url, timeout=30) as response:
                    body = json.load(response)
                break
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                time.sleep(0.2)
        first = time.perf_counter() - start
        peak = peak_bytes(server.pid)
        cpu = cpu_seconds(server.pid)
    finally:
        server.terminate()
        try:
            server.wait(30)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
    return {
        "first_answer_s": first,
        "peak": peak,
        "server_cpu_s": cpu,
        "objects": len(body["objects"]),
    }


STEPS: dict[str, Callable[..., dict[str, Any]]] = {
    "generate": step_generate,
    "bound": step_bound,
    "fit": step_fit,
    "fit-ask": step_fit_ask,
    "read": step_read,
    "read-trusted": lambda folder: step_read(folder, trust=1),
    "read-copied": step_read_copied,
    "read-text": step_read_text,
    "serve": step_serve,
    "serve-trusted": lambda folder: step_serve(folder, trust=1),
}
ALL_STEPS = tuple(STEPS)
#: The steps run by default (fit-ask repeats the fit, for runs without room for kb.nt).
DEFAULT_STEPS = tuple(step for step in ALL_STEPS if step != "fit-ask")


def run_child(step: str, folder: Path, *extra: str) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    command = [sys.executable, __file__, "--child", step, str(folder), *extra]
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"step {step} failed:\n{done.stderr[-4000:]}")
    result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


# -- the report --------------------------------------------------------------------


def mb(size: float) -> str:
    return f"{size / 1e6:,.0f} MB"


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:,.1f} ms"


def verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


class Report:
    """Prints each step's figures beside the numpy bound's: time over the
    bound's time, peak memory over the bytes of the evidence arrays."""

    def __init__(self, m: int, bound: dict[str, Any] | None) -> None:
        self.evidence_bytes = EVIDENCE_ARRAYS * 8 * m
        self.bound_s = bound["seconds"] if bound is not None else None

    @staticmethod
    def load(figures: dict[str, Any]) -> str:
        if "cpu_s" not in figures:
            return ""
        cpu = figures.get("server_cpu_s", figures["cpu_s"])
        return f"  (step: {cpu:,.0f} CPU s in all, load average {figures['load']:.1f})"

    def times(self, seconds: float) -> str:
        if self.bound_s is None:
            return ""
        return f" ({seconds / self.bound_s:,.1f}x the bound)"

    def memory(self, peak: float) -> str:
        ok = verdict(peak < MEMORY_GOAL)
        return (
            f"peak {mb(peak)} ({peak / self.evidence_bytes:,.1f}x the evidence arrays) "
            f"[goal < {mb(MEMORY_GOAL)}: {ok}]"
        )

    def bound(self, bound: dict[str, Any]) -> None:
        print(
            f"numpy bound (posterior + 2 betainc per evidence pair): {bound['seconds']:.2f} s; "
            f"peak {mb(bound['peak'])}; evidence arrays {mb(self.evidence_bytes)}",
            flush=True,
        )

    def fit(self, fit: dict[str, Any]) -> None:
        goal = ""
        if self.bound_s is not None:
            ratio = fit["fit_s"] / self.bound_s
            goal = f" [goal {FIT_RATIO_GOAL:.0f}x: {verdict(ratio <= FIT_RATIO_GOAL)}]"
        print(
            f"fit: {fit['fit_s']:.1f} s{self.times(fit['fit_s'])}{goal} (layout {fit['layout']},"
            f" {fit['stored']:,} pairs stored; PairCounts.from_arrays {fit['pairs_s']:.1f} s); "
            f"{self.memory(fit['after_fit'])}"
        )
        print(
            f"write_kb kb.nt: {fit['write_s']:.1f} s{self.times(fit['write_s'])}, "
            f"{mb(fit['file'])}; fit + write {self.memory(fit['peak'])}{self.load(fit)}",
            flush=True,
        )

    def fit_ask(self, fit: dict[str, Any]) -> None:
        goal = ""
        if self.bound_s is not None:
            ratio = fit["fit_s"] / self.bound_s
            goal = f" [goal {FIT_RATIO_GOAL:.0f}x: {verdict(ratio <= FIT_RATIO_GOAL)}]"
        print(
            f"fit (no file): {fit['fit_s']:.1f} s{self.times(fit['fit_s'])}{goal} (layout "
            f"{fit['layout']}, {fit['stored']:,} pairs stored); {self.memory(fit['after_fit'])}"
        )
        self.questions(fit, f"fit and questions: {self.memory(fit['peak'])}")

    def read(self, read: dict[str, Any], how: str) -> None:
        print(
            f"read_kb({how}): {read['read_s']:.1f} s{self.times(read['read_s'])} "
            f"[goal < {READ_GOAL:.0f} s: {verdict(read['read_s'] < READ_GOAL)}] (layout "
            f"{read['layout']}); {self.memory(read['peak'])}"
        )
        self.questions(read, "")

    def questions(self, read: dict[str, Any], after: str) -> None:
        for name, key in (
            ("objects_for, a page of 20", "page"),
            ("objects_for, every object", "whole"),
            ("actions_for 3 objects, open world", "open"),
            ("actions_for 3 objects, closed world", "closed"),
        ):
            first, median = read[key]
            goal = ""
            if key == "closed":
                goal = f" [goal < {ms(CLOSED_WORLD_GOAL)}: {verdict(median < CLOSED_WORLD_GOAL)}]"
            print(f"  {name}: first {ms(first)}, then median {ms(median)}{goal}")
        print(f"  labels of the action's objects: {read['label_counts']}")
        if after:
            print(f"  {after}")
        print(f"{self.load(read)}", flush=True)

    def serve(self, served: dict[str, Any], how: str) -> None:
        seconds = served["first_answer_s"]
        print(
            f"semkg serve{how}: first /objects answer after {seconds:.1f} s"
            f"{self.times(seconds)}; server {self.memory(served['peak'])}{self.load(served)}",
            flush=True,
        )


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        step, where, *extra = sys.argv[2:]
        measured = STEPS[step](Path(where), *map(int, extra))
        # On a shared machine the wall-clock times depend on the load: the
        # process's CPU seconds and the load average say how much.
        measured.update(cpu_s=time.process_time(), load=os.getloadavg()[0])
        print(json.dumps(measured))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=float, default=1e7, help="pairs with evidence (1e7)")
    parser.add_argument("--actions", type=int, default=10_000)
    parser.add_argument("--objects", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--steps",
        default=",".join(DEFAULT_STEPS),
        help=f"steps to run, of {','.join(ALL_STEPS)} (default: all but fit-ask); later "
        "steps use the files and figures of earlier ones kept with --keep",
    )
    parser.add_argument("--keep", type=Path, help="keep the evidence, kb.nt and figures here")
    parser.add_argument(
        "--report", action="store_true", help="print the figures kept in --keep, run nothing"
    )
    args = parser.parse_args()
    steps = [step.strip() for step in args.steps.split(",") if step.strip()]
    unknown = sorted(set(steps) - set(ALL_STEPS))
    if unknown:
        parser.error(f"unknown steps {', '.join(unknown)}; choose from {', '.join(ALL_STEPS)}")
    if args.report and args.keep is None:
        parser.error("--report needs --keep")
    m = int(args.pairs)
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        folder = args.keep
    else:
        folder = Path(tempfile.mkdtemp(prefix="semkg-bench-sparse-"))
    print(
        f"{args.actions:,} actions x {args.objects:,} objects = "
        f"{args.actions * args.objects:,} pairs, {m:,} with evidence (seed {args.seed})",
        flush=True,
    )

    def kept(step: str) -> dict[str, Any] | None:
        saved = folder / f"{step}.json"
        return json.loads(saved.read_text()) if saved.exists() else None

    def figures(step: str, *extra: str) -> dict[str, Any] | None:
        """The step's figures: measured now, or with --report those kept."""
        if args.report:
            return kept(step)
        if step not in steps:
            return None
        measured = run_child(step, folder, *extra)
        (folder / f"{step}.json").write_text(json.dumps(measured))
        return measured

    try:
        sizes = map(str, (args.actions, args.objects, m, args.seed))
        generated = figures("generate", *sizes)
        if generated is not None:
            print(f"generated in {generated['seconds']:.1f} s ({generated['episodes']:,} episodes)")
        bound = figures("bound")
        report = Report(m, bound if bound is not None else kept("bound"))
        if bound is not None:
            report.bound(bound)
        fit = figures("fit")
        if fit is not None:
            report.fit(fit)
        asked = figures("fit-ask")
        if asked is not None:
            report.fit_ask(asked)
        for step, how in (
            ("read", "checked, the default"),
            ("read-trusted", "trust=True, node index"),
            ("read-copied", "trust=True, a copy: node index after hashing the file"),
            ("read-text", "trust=True, no node index: the text parsed"),
        ):
            read = figures(step)
            if read is not None:
                report.read(read, how)
        for step, how in (("serve", ""), ("serve-trusted", " --trust")):
            served = figures(step)
            if served is not None:
                report.serve(served, how)
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
