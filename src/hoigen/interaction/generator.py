"""The learned generator (`--generator diffusion`, paper §5) behind the synthesis interface
(hoigen.synthesis.Generator): per plan step the grasp choice and standing point (as the
procedural generator chooses them: which side, which grasp, where to stand), the navigation
model walking the A* path there (hoigen.navigation.walk), and the interaction module
(hoigen.interaction.pipeline: CoarseNet, grasp optimization, RefineNet, post-processing,
FingerNet). Models are the shipped checkpoints unless folders are given.
"""

from __future__ import annotations

import numpy as np

from hoigen.clip import Clip
from hoigen.errors import HoigenError
from hoigen.interaction.pipeline import STAGES, Models
from hoigen.interaction.pipeline import interact as interact_step

DEFAULT_STEPS = 50  # DDIM steps per window
MODEL_KEYS = ("coarse", "refine", "finger", "nav")


class DiffusionGenerator:
    """The paper's low-level generator on the shipped (or given) diffusion checkpoints.

    stages: "full" (C+R+FNet), "cnet+rnet" (C+RNet) or "cnet" (CNet) — the paper's ablations;
    grasp_provider: "optimized" (the paper's grasp optimizer, started from CoarseNet's wrists) or
    "rule" (the approach's grasp as it is); steps: DDIM steps per window; models: name -> a
    checkpoint folder replacing a shipped model (keys coarse, refine, finger, nav)."""

    name = "diffusion"

    def __init__(self, scene, body, seed: int = 0, stages: str = "full", grasp_provider: str = "optimized",
                 steps: int = DEFAULT_STEPS, models: dict | None = None):
        from hoigen.grasp.provider import make_grasp_provider
        from hoigen.procedural.generator import ProceduralGenerator

        self.check_options(stages=stages, models=models)
        self.scene, self.body, self.seed = scene, body, int(seed)
        self.stages, self.steps = stages, int(steps)
        # Straight stands only: the shipped models learned from a corpus made before stands could
        # face the object from the side, and their carry breaks the speed bounds from such a stand.
        self.procedural = ProceduralGenerator(scene, body, seed, grasp_provider="rule", stand_swing=False)
        self.provider = make_grasp_provider("optimized") if grasp_provider == "optimized" else None
        self.grasp_provider = grasp_provider
        self.folders = {k: str(v) for k, v in (models or {}).items()}
        self._models: dict = {}
        self._step = 0
        self.seconds: dict[str, float] = {}  # wall time per part, summed over the steps
        for name in self._needed():  # a missing or wrong checkpoint fails before any motion is made
            self._model(name)

    @staticmethod
    def check_options(stages: str = "full", grasp_provider: str = "optimized", steps: int = DEFAULT_STEPS,
                      models: dict | None = None) -> None:
        """HoigenError in one sentence for an option value this generator cannot use."""
        if stages not in STAGES:
            raise HoigenError(f"--stages {stages!r} is not one of {', '.join(STAGES)}; pick one of them.")
        if grasp_provider not in ("optimized", "rule"):
            raise HoigenError(f"grasp provider {grasp_provider!r} is not optimized or rule; pick one of them.")
        unknown = set(models or {}) - set(MODEL_KEYS)
        if unknown:
            raise HoigenError(f"no diffusion model is called {', '.join(sorted(unknown))}; name one of "
                              f"{', '.join(MODEL_KEYS)}.")

    def _needed(self) -> tuple[str, ...]:
        return {"cnet": ("coarse", "nav"), "cnet+rnet": ("coarse", "refine", "nav")}.get(self.stages, MODEL_KEYS)

    def _model(self, name: str):
        from hoigen.diffusion.api import load
        from hoigen.diffusion.checkpoint import CheckpointError

        if name not in self._models:
            model = load(self.folders.get(name, name))
            if model.name != name:
                raise CheckpointError(f"{self.folders.get(name, name)} holds a {model.name} model, not a {name} "
                                      "model; pass a folder written by `hoigen train " + name + "`.")
            self._models[name] = model
        return self._models[name]

    def start(self) -> Clip:
        return self.procedural.start()

    def approach(self, state: Clip, task):
        return self.procedural.approach(state, task)

    def navigate(self, state: Clip, task, approach) -> Clip:
        """The navigation model's walk to the approach's standing point along an A* path around
        the scene as it is now (the planned approach path where there is none)."""
        from hoigen.navigation.walk import walk

        here = state.trans[-1, :2]
        path = self.procedural._walk_path(here, approach.stand_xy, task)
        if path is None:
            path = task.approach_path if task.approach_path is not None else np.array([here, approach.stand_xy])
        path = np.concatenate([np.asarray(path, float).reshape(-1, 2), np.asarray(approach.stand_xy, float)[None]])
        import time

        t0 = time.perf_counter()
        clip = walk(self._model("nav"), self.body, state, path, approach.stand_yaw, seed=self.seed + 1000 * self._step,
                    steps=self.steps)
        self._add({"navigation": time.perf_counter() - t0})
        return clip

    def _add(self, seconds: dict) -> None:
        for k, v in seconds.items():
            self.seconds[k] = round(self.seconds.get(k, 0.0) + float(v), 3)

    def interact(self, state: Clip, task, approach):
        from hoigen.conventions import action_text, object_noun
        from hoigen.grasp.provider import GraspRequest
        from hoigen.procedural.sequence import ObjectInfo, toward_local

        obj = ObjectInfo.from_geometry(task.geometry)
        models = Models(self._model("coarse"), self._models.get("refine") or (self._model("refine") if self.stages != "cnet" else None),
                        self._model("finger") if self.stages == "full" else None, self.steps)
        request = None
        if self.provider is not None and self.stages != "cnet":
            toward = toward_local(np.asarray(task.start_t, float), task.start_yaw, state.trans[-1, :2])
            request = GraspRequest(obj.mesh, obj.size, obj.category, toward, object_z_m=float(task.start_t[2]),
                                   support_z_m=obj.support_z_m, sdf=obj.sdf)
        text = action_text(object_noun(obj.category))  # the corpus's wording, which the models learned
        out = interact_step(models, self.body, state, task.object, obj.mesh, approach.grasp, task.start_t,
                            task.start_yaw, task.goal_t, task.goal_yaw, text, seed=self.seed + 1000 * self._step + 7,
                            stages=self.stages,
                            route=lambda a, b: self.procedural._walk_path(a, b, task, carrying=True),
                            provider=self.provider, request=request)
        self._step += 1
        self._add(out.seconds)
        return out

    def meta(self) -> dict:
        from hoigen.diffusion.api import model_folder

        return {"stages": self.stages, "grasp_provider": self.grasp_provider, "sampler": f"ddim{self.steps}",
                "checkpoints": {k: str(model_folder(self.folders.get(k, k))) for k in self._needed()},
                "stage_seconds": dict(self.seconds)}
