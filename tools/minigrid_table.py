"""The MiniGrid table of docs/envs.md: every MiniGrid id, its model or the reason it has none.

For each id minigrid registers (``MiniGrid-*``), in a child process of its own (a CPU-time limit
on the model's construction, ``--cpu``, steadier than wall time on a shared machine, and an
address-space limit, so one huge search cannot take the machine): the exact model of layout
seed 0 (``load_env_model``: its states and the seconds to build it, or the one-line refusal),
the abstraction ``auto`` chooses
(:func:`abshape.experiments.abstraction_choice.choose_abstraction`: ``objects`` where the agent
can carry objects) and its blocks, and,
with ``--steps``, ours (with that abstraction) against Q-learning: the final exact greedy success
rate, mean over ``--seeds`` seeds. The table replaces what lies between the markers
``<!-- minigrid-table:start -->`` and ``<!-- minigrid-table:end -->`` of ``--doc`` (and the rows
go to ``--json``). Rerun it when minigrid changes::

    PYTHONPATH=src python tools/minigrid_table.py --steps 100000 --seeds 3 --cpu 60 \
        --json /tmp/mg.json
"""

from __future__ import annotations

import argparse
import json
import resource
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

START, END = "<!-- minigrid-table:start -->", "<!-- minigrid-table:end -->"


def _report_progress(env_id: str) -> Any:
    """The search's progress as JSON lines on stderr (read back if the child is stopped)."""

    def show(p: Any) -> None:
        print(json.dumps({"progress": list(p)}), file=sys.stderr, flush=True)
    return show


def _reason(message: str, env_id: str) -> str:
    """The refusal without the env's name (the table's row names it)."""
    for head in (f"cannot enumerate the states of {env_id} (layout seed 0): ",
                 f"cannot reset {env_id} (layout seed 0): ", f"{env_id} (layout seed 0) ",
                 f"{env_id}: ", f"{env_id} "):
        if message.startswith(head):
            return message[len(head):]
    return message


def _cpu() -> float:
    """CPU-seconds of this process and of its children that ended (the search's workers)."""
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + kids.ru_utime + kids.ru_stime


def one(env_id: str, steps: int, seeds: int, max_states: int, train_max: int,
        workers: int = 1, model_only: bool = False) -> dict[str, Any]:
    """The row of one id (in this process; the search over ``workers`` processes)."""
    import functools

    import abshape.envs.minigrid as package
    from abshape.core import AbshapeError
    from abshape.experiments import envs_minigrid
    from abshape.experiments.abstraction_choice import choose_abstraction
    from abshape.experiments.envs import load_env_model, plan_env_run, train_on_env
    from abshape.experiments.envs_minigrid import one_model_per_env

    envs_minigrid._progress_printer = _report_progress  # (this tool's progress: to its parent)
    if workers > 1:  # (load_env_model's search, over processes: the same model)
        package.minigrid_model = functools.partial(package.minigrid_model,
                                                   workers=workers)

    row: dict[str, Any] = {"env": env_id}
    t0 = _cpu()
    with one_model_per_env():
        try:
            model = load_env_model(env_id, max_states=max_states)
        except AbshapeError as err:
            row.update(model=False, reason=_reason(str(err), env_id),
                       seconds=round(_cpu() - t0, 2))
            return row
        except Exception as err:  # (the table records what any id does)
            row.update(model=False, reason=f"{type(err).__name__}: {err}",
                       seconds=round(_cpu() - t0, 2))
            return row
        row.update(model=True, states=model.mdp.n_states, seconds=round(_cpu() - t0, 2))
        print(json.dumps({"built": row}), file=sys.stderr, flush=True)  # (kept if stopped)
        if model_only:
            return row
        _, hard = resource.getrlimit(resource.RLIMIT_CPU)
        resource.setrlimit(resource.RLIMIT_CPU, (hard, hard))  # (the cap is the build's)
        try:
            abstraction = choose_abstraction(model).name  # (what --abstraction auto picks)
            row["abstraction"] = abstraction
            plan = plan_env_run(env_id, abstraction=abstraction, steps=max(steps, 1),
                                seeds=range(seeds), max_states=max_states)
            row["blocks"] = plan.abstraction.n_blocks
            if steps and model.mdp.n_states <= train_max:
                for learner in ("ours", "q_learning"):
                    p = plan if learner == "ours" else plan_env_run(
                        env_id, abstraction=abstraction, learner=learner, steps=steps,
                        seeds=range(seeds), max_states=max_states)
                    row[learner] = round(float(train_on_env(p).success_rate), 3)
        except (AbshapeError, MemoryError) as err:  # (the model built: its row says so)
            row["abstraction_error"] = f"{type(err).__name__}: {err}"
    return row


def _child(env_id: str, args: argparse.Namespace) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--one", env_id, "--steps", str(args.steps), "--seeds",
           str(args.seeds), "--max-states", str(args.max_states), "--memory-gib",
           str(args.memory_gib), "--train-max-states", str(args.train_max_states),
           "--cpu", str(args.cpu), "--workers", str(args.workers)]
    if args.model_only:
        cmd.append("--model-only")
    t0 = time.perf_counter()
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout,
                              check=False)
        err_text, code = done.stderr, done.returncode
    except subprocess.TimeoutExpired as err:
        done = None
        err_text = err.stderr.decode() if isinstance(err.stderr, bytes) else (err.stderr or "")
        code = None
    lines = [] if done is None else [x for x in done.stdout.splitlines() if x.startswith("{")]
    if code == 0 and lines:
        return dict(json.loads(lines[-1]))
    built = [x for x in err_text.splitlines() if x.startswith('{"built"')]
    if built:  # the model was built; the step after it (the abstraction) was stopped
        kept = dict(json.loads(built[-1])["built"])
        kept["abstraction_error"] = (f"stopped after the model (exit {code}; limits "
                                     f"{args.cpu} CPU-seconds, {args.memory_gib} GiB)")
        return kept
    row: dict[str, Any] = {"env": env_id, "model": False,
                           "seconds": round(time.perf_counter() - t0, 1)}
    last = [x for x in err_text.splitlines() if x.startswith('{"progress"')]
    if code is None or code == -signal.SIGXCPU:
        cap = (f"the table's {args.cpu} CPU-seconds" if code is not None else
               f"the table's {args.timeout} s of wall time")
        row["reason"] = f"not built within {cap}"
        if last:
            found, expanded, _, bound, _ = json.loads(last[-1])["progress"]
            row.update(found=found, expanded=expanded, bound=bound, seconds=args.cpu)
            row["reason"] = (f"more than {found:,} reachable states ({expanded:,} expanded; "
                             f"bound {bound:,}, {_mib(bound)}): not built within {cap}")
        return row
    tail = (err_text.strip().splitlines() or ["?"])[-1]
    row["reason"] = (f"the child process failed ({tail[:160]}; memory limit "
                     f"{args.memory_gib} GiB)")
    return row


def _mib(states: int) -> str:
    from abshape.envs.minigrid import memory_estimate

    return memory_estimate(states)


def table(rows: list[dict[str, Any]], args: argparse.Namespace) -> str:
    """The Markdown table of the rows."""
    built = sum(r["model"] for r in rows)
    head = [f"{built} of {len(rows)} MiniGrid ids build an exact model (layout seed 0, at most "
            f"{args.max_states:,} states, {args.cpu} CPU-seconds and {args.memory_gib} GiB "
            f"each; s: the CPU-seconds of the model's construction, on a shared 2-core "
            f"machine)."]
    if args.steps:
        head.append(f" Ours (with the abstraction `auto` chose) and Q-learning: final exact greedy "
                    f"success, mean of {args.seeds} seeds at {args.steps:,} steps (models of "
                    f"at most {args.train_max_states:,} states).")
    out = ["".join(head), "", "| id | model | states | s | abstraction (blocks) | ours | Q |",
           "|---|---|---:|---:|---|---:|---:|"]
    for r in rows:
        if r["model"]:
            a = (f"{r['abstraction']} ({r.get('blocks', '-')})" if "abstraction" in r
                 else "-")  # (--model-only, or stopped after the model)
            out.append(f"| {r['env']} | yes | {r['states']:,} | {r['seconds']} | {a} | "
                       f"{r.get('ours', '-')} | {r.get('q_learning', '-')} |")
        else:
            reason = r["reason"].replace("|", "/")
            out.append(f"| {r['env']} | no: {reason} | | {r['seconds']} | | | |")
    return "\n".join(out) + "\n"


def main() -> None:
    """Build the rows (one child process per id) and write the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--one", metavar="ID", help=argparse.SUPPRESS)
    p.add_argument("--steps", type=int, default=0, help="training budget (0: no training)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--max-states", type=int, default=None,
                   help="the search's limit (default: the states that fit in --memory-gib "
                        "less 1.5 GiB for Python and its libraries)")
    p.add_argument("--train-max-states", type=int, default=50_000,
                   help="train only on models of at most this many states")
    p.add_argument("--cpu", type=int, default=60,
                   help="CPU-seconds to build each model (the search is stopped there)")
    p.add_argument("--timeout", type=int, default=1800, help="wall seconds per id, in all")
    p.add_argument("--memory-gib", type=float, default=4.0, help="address space per id")
    p.add_argument("--ids", nargs="*", default=None, help="only these ids")
    p.add_argument("--model-only", action="store_true",
                   help="record the model (states, CPU-seconds) and skip the abstraction")
    p.add_argument("--workers", type=int, default=1,
                   help="processes that step the search's states (minigrid_model's workers; "
                        "--cpu then limits each process)")
    p.add_argument("--doc", default="docs/envs.md", help="the Markdown file to update")
    p.add_argument("--json", default=None, help="also write the rows here")
    p.add_argument("--update", metavar="NOTE", default=None,
                   help="replace only the rows of --ids in --doc's table, keep the others; "
                        "NOTE (a sentence for the table's head) says where the kept rows are from")
    p.add_argument("--rows", nargs="+", metavar="JSON", default=None,
                   help="build nothing: the rows of these --json files (runs made one id at a "
                        "time, with the same --cpu and --memory-gib), in place of --ids")
    args = p.parse_args()
    warnings.simplefilter("ignore")
    if args.max_states is None:
        from abshape.envs.minigrid import BYTES_PER_STATE

        args.max_states = max(1, int((args.memory_gib - 1.5) * 2**30 / BYTES_PER_STATE))
    if args.one:
        limit = int(args.memory_gib * 2**30)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        resource.setrlimit(resource.RLIMIT_CPU, (args.cpu, args.cpu + 1200))
        print(json.dumps(one(args.one, args.steps, args.seeds, args.max_states,
                             args.train_max_states, args.workers, args.model_only)))
        return
    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the ids)

    ids = args.ids or sorted(k for k in gym.registry if k.startswith("MiniGrid-"))
    rows = []
    if args.rows:
        rows = [row for f in args.rows for row in json.loads(Path(f).read_text("utf-8"))]
        args.ids = [row["env"] for row in rows]
    for env_id in [] if args.rows else ids:
        rows.append(_child(env_id, args))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
    doc = Path(args.doc)
    text = doc.read_text(encoding="utf-8")
    if START in text and END in text and (args.update or not args.ids):
        before, rest = text.split(START, 1)
        old, after = rest.split(END, 1)
        new = table(rows, args)
        if args.update:
            new = merged(old, new, args.update)
        doc.write_text(before + START + "\n" + new + END + after, encoding="utf-8")
    else:
        print(table(rows, args))


def merged(old: str, new: str, note: str) -> str:
    """The rows of ``new`` in place of the same ids' rows of the table ``old``, the rest kept.

    The head line is ``new``'s, for the ids it built; ``note`` says where the kept rows come
    from. Rows are sorted by id; the count of ids that build is recounted over all rows.
    """
    def rows_of(text: str) -> dict[str, str]:
        return {line.split("|")[1].strip(): line for line in text.splitlines()
                if line.startswith("| MiniGrid-")}

    rows = rows_of(old)
    fresh = rows_of(new)
    rows.update(fresh)
    head = new.splitlines()[0]
    built = sum(" | yes | " in line for line in rows.values())
    head = head.split(" MiniGrid ids", 1)[1]
    head = (f"{built} of {len(rows)} MiniGrid ids build an exact model. The rows of the "
            f"{len(fresh)} ids regenerated here (layout seed 0{head.split('layout seed 0', 1)[1]}"
            f" {note}")
    lines = [head, "", *new.splitlines()[2:4], *(rows[k] for k in sorted(rows))]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
