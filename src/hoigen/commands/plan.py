"""`hoigen plan` and `hoigen eval planner`."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from hoigen.commands.common import console, seed_option, subgroup
from hoigen.planner.llm.base import DEFAULT_DEADLINE_S
from hoigen.usertext import for_console, plain


def _eval_group(app: typer.Typer) -> typer.Typer:
    return subgroup(app, "eval", "Evaluate a stage against the paper's metrics.")


def register(app: typer.Typer) -> None:
    @app.command("plan")
    def plan(
        scene: Path = typer.Option(..., "--scene", help="scene.json to plan in."),
        instruction: str = typer.Option(..., "--instruction", help="What should happen, in words."),
        out: Path = typer.Option(..., "--out", help="Folder for plan.json and plan.png."),
        llm: str = typer.Option("offline", "--llm", help="offline, openai:MODEL or replay:FILE."),
        llm_base_url: str | None = typer.Option(
            None, "--llm-base-url", help="OpenAI-compatible server (vLLM, llama.cpp, Ollama)."
        ),
        baseline: bool = typer.Option(
            False, "--baseline", help="Use the direct-position baseline instead of relations."
        ),
        seed: int = seed_option("Seed of the solver's sampling."),
        llm_timeout: float = typer.Option(DEFAULT_DEADLINE_S, "--llm-timeout",
                                          help="Seconds an LLM server may take in all (requests and retries)."),
        force: bool = typer.Option(False, "--force", help="Overwrite an existing plan."),
    ) -> None:
        """Plan an instruction: LLM relations → scene map → ordered steps → A* paths."""
        from hoigen.conventions import PLAN_PICTURE
        from hoigen.planner.pipeline import (
            existing_plan_hash,
            plan_input_hash,
            plan_scene,
        )

        resumed = (
            not force
            and scene.is_file()
            and existing_plan_hash(out) == plan_input_hash(scene, instruction, llm, seed, baseline)
            and (out / PLAN_PICTURE).exists()
        )
        with console.status("planning…"):
            path = plan_scene(scene, instruction, llm=llm, llm_base_url=llm_base_url, out_dir=out,
                              baseline=baseline, seed=seed, force=force, llm_timeout_s=llm_timeout)
        doc = json.loads(path.read_text(encoding="utf-8"))
        if resumed:
            console.print(f"[green]up to date[/]: {for_console(path)} already holds this plan.")
        llm_info = doc["llm"]
        n_steps = len(doc["steps"])
        console.print(
            f"[bold]{for_console(doc['scene'])}[/]: {n_steps} step{'s' if n_steps != 1 else ''} moving "
            f"{for_console(', '.join(s['object'] for s in doc['steps']))}; "
            f"{for_console(llm_info['backend'])}{':' + for_console(llm_info['model']) if llm_info.get('model') else ''} "
            f"answered in {llm_info['attempts']} attempt{'s' if llm_info['attempts'] != 1 else ''}."
        )
        for k, step in enumerate(doc["steps"], start=1):
            g = step["goal"]
            console.print(
                f"  {k}. {for_console(step['object'])} → ({g['position'][0]:.2f}, {g['position'][1]:.2f}, "
                f"{g['position'][2]:.2f}) yaw {g['yaw']:.0f}°  "
                f"[dim]walk {len(step['approach_path'])} / carry {len(step['carry_path'])} waypoints[/]",
                highlight=False,
            )
        for note in doc.get("notes", []):
            console.print(f"  [dim]note: {for_console(note, None)}[/]", highlight=False)
        console.print(f"wrote {for_console(path)} and {for_console(path.parent / PLAN_PICTURE)}", highlight=False)

    eval_app = _eval_group(app)

    @eval_app.command("planner")
    def eval_planner(
        instructions: Path = typer.Option(
            ..., "--instructions",
            help="JSONL evaluation file: scene, instruction, split, kind, expect per line.",
        ),
        out: Path | None = typer.Option(
            None, "--out", help="Folder for every plan.json (default: a temporary folder)."
        ),
        json_path: Path | None = typer.Option(
            None, "--json", help="Write the per-instruction records here."
        ),
        limit: int | None = typer.Option(
            None, "--limit", min=0, help="Print at most this many failures and errors."
        ),
        llm: str = typer.Option("offline", "--llm", help="offline, openai:MODEL or replay:FILE."),
        llm_base_url: str | None = typer.Option(None, "--llm-base-url"),
        seed: int = seed_option(),
        force: bool = typer.Option(False, "--force", help="Overwrite plans in --out and --json."),
    ) -> None:
        """PE_p / PE_o / R_miss of ours (relations) and the direct-position baseline, per split,
        scored from the written plans against the file's expectations (paper §5.1)."""
        from rich.progress import Progress

        from hoigen.io.atomic import check_writable, write_text
        from hoigen.planner.evaluate import (
            eval_table,
            evaluate_planner,
            paper_table,
            problem_lines,
            records_json,
        )

        if json_path is not None:
            check_writable(json_path, force)
        with Progress(console=console, transient=True) as progress:
            task = progress.add_task("instructions", total=None)

            def tick(done: int, total: int, _text: str) -> None:
                progress.update(task, completed=done, total=total)

            result = evaluate_planner(instructions, out_dir=out, llm=llm, llm_base_url=llm_base_url,
                                      seed=seed, force=force, progress=tick)
        console.print(eval_table(result))
        console.print(paper_table())
        total = len(problem_lines(result))
        lines = problem_lines(result, limit)
        console.print(f"failures and errors ({total}):" if total else "no failures or errors.")
        for line in lines:
            console.print(f"  {plain(line, None)}", highlight=False, markup=False, soft_wrap=True)
        if out is not None:
            console.print(f"plans in {for_console(out)}", highlight=False)
        if json_path is not None:
            write_text(json_path, records_json(result), force=force)
            console.print(f"wrote {for_console(json_path)}", highlight=False)
