"""``hhi-ml <verb> [hydra overrides…]``: one console script, one thin Hydra entry point per verb.

Each verb has a primary config ``conf/<verb>.yaml`` and a ``run(cfg)`` in
``hhi_ml.commands.<verb>``. A user error (:class:`~hhi_ml.errors.HhiError`) is printed as one
line and exits 2.
"""

from __future__ import annotations

import importlib
import sys

from hhi_ml.config import CONF_DIR
from hhi_ml.errors import HhiError

VERBS = {
    "simulate": "generate a simulated cohort in the canonical format (with ground truth)",
    "label": "add robot velocity labels (Kanayama tracking of the handle path), in place",
    "describe": "per-participant counts, describe() table and Pearson matrix, printed and as CSV",
    "train": "train a decoder (wrench → twist) for one participant, tracked in MLflow",
    "eval": "score a stored decoder (model=<run id | runs:/… | models:/…>) on a participant's data",
    "predict": "write a stored decoder's twist for every sample of a dataset",
    "compare": "every model × participant on held-out trials and on the study's split: the table",
    "study": "answer Q0, Q0-1, Q1, Q2, Q3 (experiment=…, profile=quick|full) with tracked runs, robot playback and a report",
    "sweep": "tune a decoder's hyperparameters with Optuna (TPE, median pruning), resumable; writes experiments/conf/experiment/best_<name>.yaml",
    "playback": "drive a robot (backend=kinematic|mujoco) with a stored decoder, open loop or with the leader in the loop (mode=closed_loop)",
    "import": "real recordings (format=motive_daq|thesis|wrench_pose_csv|rosbag input=PATH) into a canonical dataset, with a report",
    "serve": "a stored decoder live: a force sensor (source=netft|udp|replay|lsl) in, safe robot commands out (docs/serve.md)",
    "retrain": "train, check and promote decoders of participants whose data are new or changed (cron-safe; JSON summary)",
    "registry": "list|promote|rollback participant=P [version=N]: the production decoder-<participant> versions",
    "loop-train": "train a decoder in the loop behind the participant's simulated leader, labelled by the expert (DAgger rounds)",
}
# Verbs whose first word is an action (`hhi-ml registry list`): it becomes `action=<word>`.
ACTION_VERBS = {"registry": ("list", "promote", "rollback")}
# A verb whose module name is not the verb (`import` is a Python keyword).
MODULES = {"import": "import_", "loop-train": "loop_train"}
# A verb whose config is not conf/<verb>.yaml (a Python-style name for a hyphenated verb).
CONFIGS = {"loop-train": "loop_train"}
# Verbs that take a *stored* decoder: there `model=` names it (conf/model/ is the group of
# untrained models, which Hydra would otherwise try to load).
STORED_MODEL_VERBS = ("eval", "predict", "playback", "serve")


def _usage() -> str:
    width = max(map(len, VERBS))
    lines = ["usage: hhi-ml <verb> [key=value …] [--cfg job] [--help]", "", "verbs:"]
    lines += [f"  {verb:<{width}}  {text}" for verb, text in VERBS.items()]
    lines += ["", "Overrides are Hydra's (e.g. dataset.dir=data/sim seed=3); `hhi-ml <verb> --cfg job`",
              "prints the resolved config, `hhi-ml <verb> --help` the config groups."]
    return "\n".join(lines)


def startup() -> None:
    """Process-wide settings of the command line, made here rather than at import time.

    The train verb searches the workspace's ``experiments/conf`` for sweep winners; a workspace
    without any yet is normal, not worth Hydra's warning on every command.
    """
    import warnings

    from hhi_ml.models.quiet import quiet_lightning
    from hhi_ml.tracking.runs import quiet_mlflow

    warnings.filterwarnings("ignore", message=r"provider=hydra.searchpath.*experiments/conf is not available")
    quiet_lightning()  # Lightning's banners on every fit
    quiet_mlflow()  # MLflow's migration notices, progress bars and telemetry


def composition_error(verb: str, args: list[str]) -> str | None:
    """One line saying why ``verb`` with ``args`` does not compose (an unknown experiment, a
    misspelt key, a bad override), or None. Hydra would print a multi-line report and exit 1."""
    from hhi_ml.config import compose

    try:
        compose(CONFIGS.get(verb, verb), args)
    except Exception as exc:  # Hydra's composition and override-grammar errors
        lines = str(exc).strip().splitlines()
        options = [line.strip() for line in lines if line.startswith("\t") and "provider=" not in line]
        said = [line.strip() for line in lines if line.strip() and not line.startswith("\t")
                and not line.startswith(("Available options", "Config search path", "Set the environment"))]
        message = "; ".join(said[:2]) or type(exc).__name__
        if "Could not find" in message and options:
            message += f" (available: {', '.join(options)})"
        return message
    return None


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return
    verb = argv[0]
    if verb not in VERBS:
        print(f"hhi-ml: error: unknown verb {verb!r} (expected one of {', '.join(VERBS)})", file=sys.stderr)
        raise SystemExit(2)

    import hydra

    startup()
    args = argv[1:]
    if verb in ACTION_VERBS and args and args[0] in ACTION_VERBS[verb]:
        args = [f"action={args[0]}", *args[1:]]
    if verb in STORED_MODEL_VERBS:
        args = ["model_uri=" + a.split("=", 1)[1] if a.startswith("model=") else a for a in args]
    if not any(a.startswith("-") for a in args):  # --cfg, --help, -m: Hydra's own modes report for themselves
        problem = composition_error(verb, args)
        if problem:
            print(f"hhi-ml {verb}: error: {problem}", file=sys.stderr)
            raise SystemExit(2)
    module = importlib.import_module(f"hhi_ml.commands.{MODULES.get(verb, verb)}")

    def task(cfg):
        try:
            return module.run(cfg)
        except HhiError as exc:
            print(f"hhi-ml {verb}: error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None

    sys.argv = [f"hhi-ml {verb}", *args]
    hydra.main(config_path=str(CONF_DIR), config_name=CONFIGS.get(verb, verb), version_base="1.3")(task)()


if __name__ == "__main__":
    main()
