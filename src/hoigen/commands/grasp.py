"""`hoigen grasp`: optimize a grasp of one object on its own (the paper's grasp stage, §5.2.2)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import typer

from hoigen.commands.common import console, seed_option
from hoigen.usertext import for_console

GRASP_JSON = "grasp.json"
GRASP_PICTURE = "grasp.png"
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")


def _object(spec: str, size):
    """(mesh, size (3,), category, source dict) of --object CATEGORY|MESH and --size."""
    import numpy as np

    from hoigen.errors import HoigenError
    from hoigen.scene.catalog import (
        BOX_CATEGORY,
        CATEGORIES,
        catalog_mesh,
        closest_category,
    )
    from hoigen.scene.mesh import fit_to_size, load_user_mesh

    if size is not None and (len(size) != 3 or min(size) <= 0):
        raise HoigenError(f"--size needs three positive numbers W D H in metres, got {size}.")
    path = Path(spec)
    if path.suffix.lower() in MESH_SUFFIXES:
        mesh = load_user_mesh(path)
        if size is not None:
            fit_to_size(mesh, size)
        if not mesh.is_watertight:
            raise HoigenError(f"mesh {path} is not watertight, so inside and outside are undefined; "
                              "close its holes (e.g. with a mesh repair tool) and try again.")
        return mesh, np.asarray(mesh.extents, float), path.stem, {"mesh": str(path)}
    if spec == BOX_CATEGORY and size is None:
        raise HoigenError(f"--object {BOX_CATEGORY} is a plain box of any size; give it with --size W D H.")
    if spec not in CATEGORIES and spec != BOX_CATEGORY:
        hint = closest_category(spec)
        raise HoigenError(f"{spec!r} is neither a catalog category nor a mesh file (.obj, .ply, .stl, .glb); "
                          + (f"did you mean {hint!r}?" if hint else f"choose one of {', '.join(CATEGORIES)}."))
    size_arr = np.asarray(size if size is not None else CATEGORIES[spec].default_size, float)
    size = list(size_arr)
    return catalog_mesh(spec, size_arr), size_arr, spec, {"category": spec}


def _wrist_poses(specs: list[str]):
    """--wrist-pose SIDE:x,y,z,rx,ry,rz (object frame, metres and axis-angle radians) -> starts."""
    import numpy as np

    from hoigen.errors import HoigenError
    from hoigen.geometry.rotations import axis_angle_to_matrix

    starts = {}
    for spec in specs:
        side, _, nums = spec.partition(":")
        try:
            values = [float(v) for v in nums.split(",")]
        except ValueError:
            values = []
        if side not in ("left", "right") or len(values) != 6:
            raise HoigenError(f"--wrist-pose {spec!r} must look like right:x,y,z,rx,ry,rz (object frame, metres "
                              "and axis-angle radians).")
        if side in starts:
            raise HoigenError(f"--wrist-pose gives the {side} hand twice; give each hand once.")
        starts[side] = (axis_angle_to_matrix(np.array(values[3:])), np.array(values[:3]))
    return starts


def register(app: typer.Typer) -> None:
    @app.command("grasp")
    def grasp(
        obj: str = typer.Option(..., "--object", help="Catalog category (large_box, floor_lamp, ...) or a mesh file."),
        size: tuple[float, float, float] | None = typer.Option(
            None, "--size", help="Object size W D H in metres (three values).", show_default=False),
        wrist_pose: list[str] = typer.Option(
            [], "--wrist-pose", help="Start wrist pose SIDE:x,y,z,rx,ry,rz in the object frame (repeat per hand); "
                                     "default: the rule provider's."),
        two_hands: bool = typer.Option(False, "--two-hands", help="Grasp with both hands."),
        one_hand: bool = typer.Option(False, "--one-hand", help="Grasp with one hand (the right)."),
        out: Path = typer.Option(..., "--out", help=f"Folder for {GRASP_JSON} and {GRASP_PICTURE}."),
        seed: int = seed_option("Seed of the optimizer's sampling."),
        iterations: int = typer.Option(200, "--iterations", min=1, help="Optimizer iterations."),
        candidates: int = typer.Option(12, "--candidates", min=1, help="Candidate grasps optimized at once."),
        device: str = typer.Option("cpu", "--device", help="torch device: cpu or cuda."),
        force: bool = typer.Option(False, "--force", help="Overwrite an existing grasp."),
    ) -> None:
        """Optimize a grasp of one object: wrist poses and finger angles (JSON), a picture, energies."""
        import numpy as np
        import torch

        from hoigen.body.skeleton import default_body
        from hoigen.errors import HoigenError
        from hoigen.grasp import GraspRequest
        from hoigen.grasp.optimizer import (
            GraspWarning,
            OptimizedGraspProvider,
            OptimizerConfig,
        )
        from hoigen.grasp.report import draw_grasp, grasp_doc
        from hoigen.io.atomic import (
            atomic_path,
            check_out_dir,
            check_writable,
            write_text,
        )
        from hoigen.scene.mesh import MeshSDF

        if two_hands and one_hand:
            raise HoigenError("--two-hands and --one-hand contradict each other; give at most one.")
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise HoigenError(f"--device {device} asked for a GPU but torch sees none; use --device cpu.")
        out = check_out_dir(out)
        json_path, png_path = out / GRASP_JSON, out / GRASP_PICTURE
        for p in (json_path, png_path):
            check_writable(p, force)
        mesh, size_arr, category, source = _object(obj, size)
        starts = _wrist_poses(wrist_pose)
        style = "two_hand" if two_hands else "one_hand" if one_hand else None
        if starts and style == "two_hand" and len(starts) != 2:
            raise HoigenError("--two-hands with --wrist-pose needs a start pose for both hands.")
        sdf = MeshSDF(mesh)
        request = GraspRequest(mesh, size_arr, category, np.array([0.0, 1.0]), style=style,
                               side="right" if one_hand else None, wrist_start=starts or None, sdf=sdf)
        body = default_body()
        provider = OptimizedGraspProvider(OptimizerConfig(iterations=iterations, candidates=candidates),
                                          seed=seed, device=device)
        with console.status("optimizing the grasp…"), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", GraspWarning)
            result = provider.optimize(body, request)
        source["size"] = [round(float(s), 4) for s in size_arr]
        with atomic_path(png_path, force) as tmp:
            draw_grasp(tmp, body, mesh, result, sdf, title=f"{category} ({result.grasp.style})")
        write_text(json_path, json.dumps(grasp_doc(result, source), indent=1) + "\n", force=force)

        w = provider.config.weights
        console.print(f"[bold]{for_console(category)}[/] {result.grasp.style}: energy {result.start_energy:.3f} → "
                      f"{result.energy:.3f} in {result.wall_s:.1f} s ({len(result.history)} of {iterations} iterations × {candidates} "
                      f"candidates, {result.candidates_passed} passed)", highlight=False)
        for k, v in result.terms.items():
            console.print(f"  E_{k:<6} {v:10.5f}  × {getattr(w, k):>5g} = {v * getattr(w, k):9.4f}", highlight=False)
        for oc in result.hands:
            console.print(f"  {oc.side}: contacts within {np.abs(oc.contact_distance_m).max() * 1000:.1f} mm, "
                          f"penetration {oc.penetration_m * 1000:.1f} mm", highlight=False)
        for c in caught:
            console.print(f"[yellow]warning[/]: {for_console(c.message, None)}", highlight=False)
        console.print(f"wrote {for_console(json_path)} and {for_console(png_path)}", highlight=False)
