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
    "study": "answer Q0, Q0-1, Q1, Q2 (experiment=…, profile=quick|full) with tracked runs and a report",
    "sweep": "tune a decoder's hyperparameters with Optuna (TPE, median pruning), resumable; writes experiment/best_<name>.yaml",
}
# Verbs that take a *stored* decoder: there `model=` names it (conf/model/ is the group of
# untrained models, which Hydra would otherwise try to load).
STORED_MODEL_VERBS = ("eval", "predict")


def _usage() -> str:
    width = max(map(len, VERBS))
    lines = ["usage: hhi-ml <verb> [key=value …] [--cfg job] [--help]", "", "verbs:"]
    lines += [f"  {verb:<{width}}  {text}" for verb, text in VERBS.items()]
    lines += ["", "Overrides are Hydra's (e.g. dataset.dir=data/sim seed=3); `hhi-ml <verb> --cfg job`",
              "prints the resolved config, `hhi-ml <verb> --help` the config groups."]
    return "\n".join(lines)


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

    module = importlib.import_module(f"hhi_ml.commands.{verb}")

    def task(cfg):
        try:
            return module.run(cfg)
        except HhiError as exc:
            print(f"hhi-ml {verb}: error: {exc}", file=sys.stderr)
            raise SystemExit(2) from None

    args = argv[1:]
    if verb in STORED_MODEL_VERBS:
        args = ["model_uri=" + a.split("=", 1)[1] if a.startswith("model=") else a for a in args]
    sys.argv = [f"hhi-ml {verb}", *args]
    hydra.main(config_path=str(CONF_DIR), config_name=verb, version_base="1.3")(task)()


if __name__ == "__main__":
    main()
