"""Loaders of the real datasets into `Sequence`s, each from a folder the user gives:
FullBodyManipulation (OMOMO / CHOIS layout), GRAB, and AMASS SMPL-X with HumanML3D texts.

Joints come from the smplx package when HOIGEN_SMPLX_DIR is set, else from the default body's
FK; each sequence's `source` says which. Everything is resampled to conventions.FPS. A pickle
(OMOMO's joblib files, GRAB's object arrays) is only loaded from the path given, after a
one-line warning that loading a pickle runs code.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hoigen.conventions import (
    ANKLE,
    FOOT_CONTACT_HEIGHT_ANKLE_M,
    FPS,
    HAND_CONTACT_DISTANCE_M,
    HAND_JOINTS,
    WRIST,
)
from hoigen.data.sequence import DataError, Sequence

OMOMO_PICKLES = {"train": "train_diffusion_manip_seq_joints24.p", "test": "test_diffusion_manip_seq_joints24.p"}
OMOMO_MESHES = "captured_objects"
OMOMO_TEXTS = "omomo_text_anno_json_data"
OMOMO_CONTACTS = "contact_labels_w_semantics_npy_files"
OMOMO_TRAIN_SUBJECTS = range(1, 16)  # sub1 .. sub15 train, sub16 .. sub17 test
OMOMO_SKIPPED = ("vacuum", "mop")
OMOMO_FPS = 30
GRAB_MESHES = Path("tools") / "object_meshes" / "contact_meshes"
HUMANML3D_TEXTS = "texts"
HUMANML3D_INDEX = "index.csv"  # source_path,start_frame,end_frame,new_name
HUMANML3D_FPS = 20  # index.csv frames count HumanML3D's 20 fps pose_data

Warn = Callable[[str], None]


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr)


def pickle_warning(path: Path, warn: Warn) -> None:
    warn(f"warning: loading {path} runs code from a pickle; only load files you trust.")


# --- shared -----------------------------------------------------------------------------------


def body_joints(trans, root_orient, pose_body, pose_hand, betas=None) -> tuple[np.ndarray, str]:
    """World joints (T, 55, 3) and a note of the body that made them: SMPL-X (smplx package,
    HOIGEN_SMPLX_DIR) when set, else the default body's FK."""
    from hoigen.body.smplx_body import load_body

    smplx = bool(os.environ.get("HOIGEN_SMPLX_DIR"))
    b = None if betas is None else np.asarray(betas, np.float64).reshape(-1)[:10]
    body = load_body(betas=b) if smplx else load_body()
    joints, _ = body.fk(trans, root_orient, pose_body, pose_hand)
    joints = np.asarray(joints.detach().cpu() if hasattr(joints, "detach") else joints, np.float64)
    return joints, ("SMPL-X joints (smplx)" if smplx else "default-body FK joints")


def resample(times_in: np.ndarray, fps_out: int, positions: dict, rotations: dict) -> tuple[dict, dict]:
    """Positions (linear) and axis-angle or matrix rotations (slerp) at fps_out over the span of
    `times_in` (T,) seconds."""
    from hoigen.geometry.interpolation import (
        interpolate_positions,
        interpolate_rotations,
    )
    from hoigen.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle

    t_out = np.arange(0.0, times_in[-1] + 1e-9, 1.0 / fps_out)
    pos = {k: np.asarray(interpolate_positions(times_in, np.asarray(v, np.float64), t_out)) for k, v in positions.items()}
    rot = {}
    for k, v in rotations.items():
        v = np.asarray(v, np.float64)
        if v.shape[-2:] == (3, 3):
            rot[k] = np.asarray(interpolate_rotations(times_in, v, t_out))
        else:
            R = np.asarray(axis_angle_to_matrix(v.reshape(len(v), -1, 3)))
            out = np.asarray(matrix_to_axis_angle(np.asarray(interpolate_rotations(times_in, R, t_out))))
            rot[k] = out.reshape(len(t_out), -1)
    return pos, rot


def kinematic_contacts(joints: np.ndarray, mesh, object_trans, object_rot) -> np.ndarray:
    """(T, 4) contacts where a dataset has none per hand: a hand touches when one of its joints
    (wrist and fingers) is within HAND_CONTACT_DISTANCE_M of the object surface (CHOIS's rule);
    a foot when its ankle is under FOOT_CONTACT_HEIGHT_ANKLE_M above the lowest ankle height."""
    from hoigen.data.bps import SurfaceIndex

    T = len(joints)
    out = np.zeros((T, 4))
    if mesh is not None:
        surface = SurfaceIndex(mesh)
        for c, side in enumerate(("left", "right")):
            idx = [WRIST[side]] + [j for j in HAND_JOINTS if (j < 40) == (side == "left")]
            p = np.einsum("tji,tnj->tni", object_rot, joints[:, idx] - object_trans[:, None])
            out[:, c] = surface.distance(p).min(1) < HAND_CONTACT_DISTANCE_M
    floor = min(joints[:, ANKLE["left"], 2].min(), joints[:, ANKLE["right"], 2].min())
    for c, side in ((2, "left"), (3, "right")):
        out[:, c] = joints[:, ANKLE[side], 2] - floor < FOOT_CONTACT_HEIGHT_ANKLE_M
    return out


def _need(path: Path, what: str) -> Path:
    if not path.exists():
        raise DataError(f"{path} is missing; {what}.")
    return path


def _array(d, key: str, path: Path, shape_tail: tuple, name: str = "") -> np.ndarray:
    if key not in d:
        raise DataError(f"{path} has no '{key}'{name}; it is not in the expected layout.")
    a = np.asarray(d[key], np.float64)
    if a.ndim != len(shape_tail) + 1 or any(s not in (-1, n) for s, n in zip(shape_tail, a.shape[1:])):
        want = "(T, " + ", ".join(str(s) for s in shape_tail) + ")"
        raise DataError(f"{path}: '{key}'{name} has shape {a.shape}, expected {want}.")
    return a


def _load_mesh(path: Path, scale: float = 1.0):
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:
        raise DataError(f"{path} is not a readable mesh ({e}).") from None
    if len(mesh.faces) == 0:
        raise DataError(f"{path} has no faces; it is not an object mesh.")
    if scale != 1.0:
        mesh.apply_scale(scale)
    return mesh


# --- FullBodyManipulation (OMOMO / CHOIS) -----------------------------------------------------


def omomo_split(seq_name: str) -> str:
    """`train` for subjects 1-15, `test` for 16-17 (from the name, e.g. sub16_clothesstand_000)."""
    try:
        subject = int(seq_name.split("_")[0].removeprefix("sub"))
    except ValueError:
        raise DataError(f"sequence name {seq_name!r} does not start with subN_; it is not an OMOMO name.") from None
    return "train" if subject in OMOMO_TRAIN_SUBJECTS else "test"


def _omomo_text(root: Path, name: str) -> str:
    path = root / OMOMO_TEXTS / f"{name}.json"
    if not path.is_file():
        return ""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as e:
        raise DataError(f"{path} is not valid JSON ({e}).") from None
    if isinstance(doc, dict):
        doc = doc.get(name, next(iter(doc.values()), ""))
    if isinstance(doc, list):
        doc = doc[0] if doc else ""
    return str(doc)


def load_omomo(root: str | os.PathLike, split: str = "train", limit: int | None = None,
               warn: Warn = _stderr) -> list[Sequence]:
    """FullBodyManipulation sequences of `split` ("train" | "test") from the dataset folder
    `root` (the joblib pickles, captured_objects/, the text JSONs and contact npys)."""
    root = Path(root)
    if split not in OMOMO_PICKLES:
        raise DataError(f"unknown OMOMO split {split!r}; choose train or test.")
    path = _need(root / OMOMO_PICKLES[split], f"pass the FullBodyManipulation folder that holds {OMOMO_PICKLES[split]}")
    import joblib

    pickle_warning(path, warn)
    try:
        data = joblib.load(path)
    except Exception as e:
        raise DataError(f"{path} is not a readable joblib pickle ({type(e).__name__}: {e}).") from None
    items = list(data.values()) if isinstance(data, dict) else list(data) if isinstance(data, list) else None
    if items is None or not all(isinstance(v, dict) for v in items):
        raise DataError(f"{path} does not hold a dict or list of per-sequence dicts; it is not the OMOMO layout.")
    out = []
    for item in items:
        name = str(item.get("seq_name", ""))
        if not name:
            raise DataError(f"{path} has a sequence without 'seq_name'; it is not the OMOMO layout.")
        obj = name.split("_")[1] if "_" in name else ""
        if obj in OMOMO_SKIPPED:
            continue
        where = f" of {name}"
        trans = _array(item, "trans", path, (3,), where)
        T = len(trans)
        root_orient = _array(item, "root_orient", path, (3,), where)
        pose_body = _array(item, "pose_body", path, (63,), where)
        obj_trans = _array(item, "obj_trans", path, (3, 1), where)[:, :, 0]
        obj_rot = _array(item, "obj_rot", path, (3, 3), where)
        scale = float(np.asarray(item.get("obj_scale", np.ones(T)), np.float64).reshape(-1)[0])
        t2j = np.asarray(item.get("trans2joint", np.zeros(3)), np.float64).reshape(-1)[:3]
        pelvis = trans - t2j  # CHOIS: trans2joint = -(rest pelvis offset from the SMPL-X origin)
        mesh = _load_mesh(_need(root / OMOMO_MESHES / f"{obj}_cleaned_simplified.obj",
                                f"the OMOMO object mesh of {name} should be there"), scale)
        pose_hand = np.zeros((T, 90))
        joints, how = body_joints(pelvis, root_orient, pose_body, pose_hand, item.get("betas"))
        cpath = root / OMOMO_CONTACTS / f"{name}.npy"
        if cpath.is_file():
            try:
                contacts = np.load(cpath, allow_pickle=False).astype(np.float64)
            except (OSError, ValueError) as e:
                raise DataError(f"{cpath} is not a readable npy file ({e}).") from None
            if contacts.shape != (T, 4):
                raise DataError(f"{cpath} has shape {contacts.shape}, expected ({T}, 4) for {name}.")
            contact_note = "contacts from the dataset"
        else:
            contacts = kinematic_contacts(joints, mesh, obj_trans, obj_rot)
            contact_note = "kinematic contacts"
        out.append(Sequence(
            name=name, trans=pelvis, root_orient=root_orient, pose_body=pose_body, pose_hand=pose_hand,
            joints=joints, contacts=contacts, text=_omomo_text(root, name), object_name=obj,
            object_category=obj, object_mesh=mesh, object_trans=obj_trans, object_rot=obj_rot,
            source=f"FullBodyManipulation {path.name}; {how}; {contact_note}", split=omomo_split(name),
            fps=OMOMO_FPS, betas=np.asarray(item.get("betas", np.zeros(16)), np.float64).reshape(-1)))
        if limit is not None and len(out) >= limit:
            break
    return out


# --- GRAB -------------------------------------------------------------------------------------


def _grab_params(d, key: str, path: Path) -> dict:
    if key not in d:
        raise DataError(f"{path} has no '{key}'; it is not a GRAB sequence file.")
    v = d[key]
    v = v.item() if isinstance(v, np.ndarray) and v.dtype == object else v
    if not isinstance(v, dict) or not isinstance(v.get("params"), dict):
        raise DataError(f"{path}: '{key}' has no 'params' dict; it is not a GRAB sequence file.")
    return v


def load_grab_sequence(path: str | os.PathLike, grab_root: str | os.PathLike | None = None,
                       warn: Warn = _stderr) -> Sequence:
    """One GRAB sequence npz (`body`, `object`, `contact`, `framerate`, ...), its object mesh from
    `grab_root/tools/object_meshes/contact_meshes/{obj}.ply` (or the path the file names),
    resampled to FPS. Hand poses must be full axis-angle (45 per hand)."""
    path = Path(_need(Path(path), "pass a GRAB sequence file"))
    grab_root = Path(grab_root) if grab_root is not None else path.parent.parent.parent
    pickle_warning(path, warn)
    try:
        d = dict(np.load(path, allow_pickle=True))
    except Exception as e:
        raise DataError(f"{path} is not a readable npz file ({type(e).__name__}: {e}).") from None
    body = _grab_params(d, "body", path)["params"]
    obj = _grab_params(d, "object", path)
    T = None
    arr = {}
    for k, n in (("transl", 3), ("global_orient", 3), ("body_pose", 63), ("left_hand_pose", -1),
                 ("right_hand_pose", -1)):
        arr[k] = _array(body, k, path, (n,), " in body params")
    for side in ("left", "right"):
        if arr[f"{side}_hand_pose"].shape[1] != 45:
            raise DataError(f"{path}: {side}_hand_pose has {arr[f'{side}_hand_pose'].shape[1]} values per frame "
                            "(PCA); export GRAB with full 45-value hand poses (use_pca=False).")
    o_t = _array(obj["params"], "transl", path, (3,), " in object params")
    o_r = _array(obj["params"], "global_orient", path, (3,), " in object params")
    T = len(arr["transl"])
    if any(len(a) != T for a in (*arr.values(), o_t, o_r)):
        raise DataError(f"{path}: body and object arrays have different frame counts.")
    fps_in = float(np.asarray(d.get("framerate", 120.0)))
    obj_name = str(np.asarray(d.get("obj_name", path.stem.split("_")[0])))
    mesh_rel = obj.get("object_mesh")
    mesh_path = grab_root / GRAB_MESHES / f"{obj_name}.ply"
    if mesh_rel is not None and (grab_root / str(mesh_rel)).is_file():
        mesh_path = grab_root / str(mesh_rel)
    mesh = _load_mesh(_need(mesh_path, f"the GRAB object mesh of {path.name} should be there"))
    from hoigen.geometry.rotations import axis_angle_to_matrix

    times = np.arange(T) / fps_in
    pos, rot = resample(times, FPS, {"trans": arr["transl"], "object_trans": o_t},
                        {"root_orient": arr["global_orient"], "pose_body": arr["body_pose"],
                         "pose_hand": np.concatenate([arr["left_hand_pose"], arr["right_hand_pose"]], 1),
                         "object_rot": np.asarray(axis_angle_to_matrix(o_r))})
    joints, how = body_joints(pos["trans"], rot["root_orient"], rot["pose_body"], rot["pose_hand"], body.get("betas"))
    contacts = kinematic_contacts(joints, mesh, pos["object_trans"], rot["object_rot"])
    intent = str(np.asarray(d.get("motion_intent", ""))) if "motion_intent" in d else ""
    text = f"{intent} the {obj_name}".strip() if intent else ""
    return Sequence(
        name=path.stem if path.parent.name == "" else f"{path.parent.name}_{path.stem}", trans=pos["trans"],
        root_orient=rot["root_orient"], pose_body=rot["pose_body"], pose_hand=rot["pose_hand"], joints=joints,
        contacts=contacts, text=text, object_name=obj_name, object_category=obj_name, object_mesh=mesh,
        object_trans=pos["object_trans"], object_rot=rot["object_rot"],
        source=f"GRAB {path.name} at {fps_in:g} fps resampled to {FPS}; {how}; kinematic contacts", split="train")


def load_grab(root: str | os.PathLike, subjects: tuple[str, ...] | None = None, limit: int | None = None,
              warn: Warn = _stderr) -> list[Sequence]:
    """Every GRAB sequence under `root/grab/s*/` (or `root/s*/`)."""
    root = Path(_need(Path(root), "pass the GRAB folder"))
    base = root / "grab" if (root / "grab").is_dir() else root
    files = sorted(p for p in base.glob("s*/*.npz") if subjects is None or p.parent.name in subjects)
    if not files:
        raise DataError(f"{base} has no s*/*.npz sequence files; pass the GRAB folder.")
    files = files[:limit] if limit is not None else files
    pickle_warning(base / "s*" / "*.npz", warn)  # once for the folder
    return [load_grab_sequence(f, root, warn=lambda msg: None) for f in files]


# --- AMASS SMPL-X + HumanML3D -----------------------------------------------------------------


def _humanml3d_text(texts_dir: Path | None, stem: str) -> str:
    if texts_dir is None:
        return ""
    path = texts_dir / f"{stem}.txt"
    if not path.is_file():
        return ""
    first = path.read_text(encoding="utf-8").strip().splitlines()
    return first[0].split("#")[0].strip() if first else ""  # caption#tokens#start#end


def load_amass_sequence(path: str | os.PathLike, texts_dir: str | os.PathLike | None = None) -> Sequence:
    """One AMASS SMPL-X npz (trans, root_orient, pose_body, pose_hand, betas,
    mocap_frame_rate; or `poses` (T, 165)) resampled to FPS, with the HumanML3D text
    `texts_dir/{stem}.txt` when there is one. No pickle is loaded."""
    path = Path(_need(Path(path), "pass an AMASS SMPL-X npz file"))
    try:
        d = dict(np.load(path, allow_pickle=False))
    except ValueError as e:
        raise DataError(f"{path} holds Python objects or is damaged ({e}); AMASS npz files hold plain arrays.") \
            from None
    except Exception as e:
        raise DataError(f"{path} is not a readable npz file ({type(e).__name__}: {e}).") from None
    if "mocap_frame_rate" in d or "mocap_framerate" in d:
        fps_in = float(d.get("mocap_frame_rate", d.get("mocap_framerate")))
    else:
        raise DataError(f"{path} has no 'mocap_frame_rate'; it is not an AMASS SMPL-X file.")
    trans = _array(d, "trans", path, (3,))
    if "root_orient" in d:
        root_orient = _array(d, "root_orient", path, (3,))
        pose_body = _array(d, "pose_body", path, (63,))
        pose_hand = _array(d, "pose_hand", path, (90,)) if "pose_hand" in d else np.zeros((len(trans), 90))
    elif "poses" in d:
        poses = _array(d, "poses", path, (165,), " (SMPL-X: 55 joints x 3)")
        root_orient, pose_body, pose_hand = poses[:, :3], poses[:, 3:66], poses[:, 75:165]
    else:
        raise DataError(f"{path} has neither 'root_orient' nor 'poses'; it is not an AMASS SMPL-X file.")
    if not (len(root_orient) == len(pose_body) == len(pose_hand) == len(trans)):
        raise DataError(f"{path}: trans and pose arrays have different frame counts.")
    pos, rot = resample(np.arange(len(trans)) / fps_in, FPS, {"trans": trans},
                        {"root_orient": root_orient, "pose_body": pose_body, "pose_hand": pose_hand})
    joints, how = body_joints(pos["trans"], rot["root_orient"], rot["pose_body"], rot["pose_hand"], d.get("betas"))
    contacts = kinematic_contacts(joints, None, None, None)
    return Sequence(
        name=path.stem, trans=pos["trans"], root_orient=rot["root_orient"], pose_body=rot["pose_body"],
        pose_hand=rot["pose_hand"], joints=joints, contacts=contacts,
        text=_humanml3d_text(None if texts_dir is None else Path(texts_dir), path.stem), kind="locomotion",
        source=f"AMASS {path.name} at {fps_in:g} fps resampled to {FPS}; {how}; kinematic foot contacts",
        split="train", betas=None if "betas" not in d else np.asarray(d["betas"], np.float64))


def humanml3d_index(humanml3d: Path) -> dict[str, list[tuple[str, float, float]]]:
    """HumanML3D's index.csv as {AMASS path without extension (e.g. KIT/3/walk_01_poses):
    [(new_name, start_s, end_s), ...]}."""
    import csv

    path = humanml3d / HUMANML3D_INDEX
    out: dict[str, list[tuple[str, float, float]]] = {}
    try:
        with path.open(newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                src = row["source_path"].replace("\\", "/")
                key = src.split("pose_data/", 1)[-1].rsplit(".", 1)[0]
                out.setdefault(key, []).append((Path(row["new_name"]).stem, int(row["start_frame"]) / HUMANML3D_FPS,
                                                int(row["end_frame"]) / HUMANML3D_FPS))
    except (KeyError, ValueError) as e:
        raise DataError(f"{path} is not HumanML3D's index (source_path,start_frame,end_frame,new_name): {e}.") from None
    return out


def load_amass(root: str | os.PathLike, humanml3d: str | os.PathLike | None = None,
               limit: int | None = None) -> list[Sequence]:
    """Every `*.npz` under the AMASS folder `root` (shape.npz files skipped). With a HumanML3D
    folder: its index.csv, when present, cuts each AMASS file into the named clips (texts from
    `texts/{new_name}.txt`); without one, texts are matched by the AMASS file's stem."""
    root = Path(_need(Path(root), "pass the AMASS SMPL-X folder"))
    texts, index = None, None
    if humanml3d is not None:
        texts = _need(Path(humanml3d) / HUMANML3D_TEXTS, "pass the HumanML3D folder that holds texts/")
        if (Path(humanml3d) / HUMANML3D_INDEX).is_file():
            index = humanml3d_index(Path(humanml3d))
    files = sorted(p for p in root.rglob("*.npz") if p.stem != "shape")
    if not files:
        raise DataError(f"{root} has no .npz files; pass the AMASS SMPL-X folder.")
    out = []
    for f in files:
        if index is None:
            out.append(load_amass_sequence(f, texts))
        else:
            clips = index.get(f.relative_to(root).with_suffix("").as_posix(), [])
            if not clips:
                continue
            seq = load_amass_sequence(f, None)
            for name, a_s, b_s in clips:
                a, b = round(a_s * seq.fps), min(round(b_s * seq.fps), seq.num_frames)
                if b - a < 2:
                    continue
                clip = seq.slice(a, b)
                clip.name, clip.text = name, _humanml3d_text(texts, name)
                clip.source = f"{seq.source}; HumanML3D clip {name} [{a}, {b})"
                out.append(clip)
        if limit is not None and len(out) >= limit:
            break
    return out[:limit] if limit is not None else out
