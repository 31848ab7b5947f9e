"""The model card (``README.md``) of a trained model, in the shape of LeRobot's own
(``lerobot/templates/lerobot_modelcard_template.md``): YAML front matter, what the model is,
inputs and outputs, the datasets it was trained on (repo id, version, content hash, split),
the training configuration and exact command, the test metrics and the training curve."""

from __future__ import annotations

import json

import yaml

SUMMARY = {
    "pano_autoencoder": (
        "The RGBD autoencoder of *Learning Your Way Without Map or Compass* (pano): 6 stride-2 "
        "conv layers with BatchNorm and ReLU and 6 transposed-conv layers, trained on the MSE "
        "of the reconstruction. Its encoder embeds every frame the policy and the goal checker "
        "see."),
    "pano_nav": (
        "The navigation policy of *Learning Your Way Without Map or Compass* (pano): the "
        "embeddings of the last frames and of the goal's 8-view panorama through fully "
        "connected layers to forward / left / right (argmax at test). The encoder travels "
        "inside it."),
    "pano_goal_checker": (
        "The goal checker of *Learning Your Way Without Map or Compass* (pano), a LeRobot "
        "reward model: P(the current view is at the goal shown by the panorama), from the "
        "current embedding and a 1-D convolution over the 8 goal-view embeddings."),
}

LOAD = {
    "pano_goal_checker": ("from lerobot.rewards.factory import get_reward_model_class",
                          "get_reward_model_class"),
}
DEFAULT_LOAD = ("from lerobot.policies.factory import get_policy_class", "get_policy_class")


def _value(v) -> str:
    return f"{v:.4f}" if isinstance(v, float) else str(v)


def model_card(task, record: dict, report: dict) -> str:
    """The card of the model ``task`` just trained (``record``: training.json)."""
    kind = record["type"]
    datasets = record["datasets"]
    front = {"license": "apache-2.0", "library_name": "lerobot", "pipeline_tag": "robotics",
             "tags": sorted({"robotics", "lerobot", "pano", "visual-navigation", kind}),
             "model_name": kind, "datasets": [d["repo_id"] for d in datasets.values()]}
    load_import, load_fn = LOAD.get(kind, DEFAULT_LOAD)
    lines = ["---", yaml.safe_dump(front, sort_keys=False).strip(), "---", "",
             f"# Model Card for {task.name()}", "", SUMMARY[kind], "",
             "Trained with `pano-policy train` (pano, docs/models.md); "
             "the environment is one of pano's procedural stand-ins or a user's scan.", "",
             "## Model Details", "", "- **License:** apache-2.0", f"- **Type:** `{kind}`",
             f"- **Environment:** `{task.request.env}`",
             f"- **Input resolution:** {task.resolution}×{task.resolution} RGBD",
             ""]
    if "autoencoder_sha256" in record:
        lines += [f"- **Autoencoder:** `{task.autoencoder_folder.name}` (sha256 "
                  f"`{record['autoencoder_sha256']}`): its encoder is inside this model", ""]
    lines += ["## Training Datasets", "", "| repo id | kind | version | content sha256 | "
              "episodes (train) | frames |", "|---|---|---|---|---|---|"]
    lines += [f"| `{d['repo_id']}` | {d['kind']} | {d['version']} | `{d['content_sha256'][:16]}…` "
              f"| {d['episodes']} ({d['train_episodes']}) | {d['frames']} |"
              for d in datasets.values()]
    lines += ["", f"Split: **{record['split']}** (`goal`: the datasets' own, test goals never "
              "seen in training; `paper`: the paper's random split over the training goals' "
              "data).", "", "## Training Configuration", "", "| setting | value |", "|---|---|"]
    lines += [f"| {k.replace('_', ' ')} | {v} |" for k, v in record["schedule"].items()]
    lines += ["| optimizer | Adam |", f"| best epoch | {report['best_epoch']} |", "",
              "```bash", record["command"], "```", "", "![training curve](training_curve.png)",
              "", "## Evaluation (test split)", "", "| metric | value |", "|---|---|"]
    lines += [f"| {k} | {_value(v)} |" for k, v in report.items()
              if isinstance(v, (int, float, str)) and k != "best_epoch"]
    for name in ("by_kind", "per_class"):
        if name in report:
            lines += ["", f"{name.replace('_', ' ')}:", "", "```json",
                      json.dumps(report[name], indent=1), "```"]
    for png in ("reconstructions.png", "confusion.png"):
        if (png == "reconstructions.png") == (kind == "pano_autoencoder") and (
                png != "confusion.png" or kind == "pano_nav"):
            lines += ["", f"![{png[:-4]}]({png})"]
    lines += ["", "## How to Get Started with the Model", "", "```python", "import pano_policy  "
              "# registers pano's models with LeRobot's factories", load_import, "",
              f"model = {load_fn}(\"{kind}\").from_pretrained(\"path/to/{task.folder.name}\")"
              "  # this folder", "```",
              "", "All files are JSON, safetensors, PNG and Markdown: nothing is pickled.", ""]
    return "\n".join(lines)
