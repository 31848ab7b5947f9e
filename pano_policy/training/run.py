"""``pano-policy train``: each model as a registered task that finds its datasets, trains
with the ``Trainer`` and writes a self-contained model folder.

A model folder (``<out>/<prefix>/<env>-<type>[-<variant>]``, named like a Hub repo id) holds
``config.json``, ``model.safetensors``, the processors' files, ``README.md`` (the model card),
``metrics.json``, ``training.json`` (what it was trained from: datasets, autoencoder, schedule,
the hash of all that) and its PNGs. It is written to a ``.partial`` folder and renamed when
complete; the same request again finds the same ``training.json`` hash and says up to date.
"""

from __future__ import annotations

import json
import shlex
import shutil
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from pano_dataset.atomic import partial_path
from pano_dataset.errors import PanoError
from pano_dataset.format.features import ACTION, DEPTH, REWARD, RGB
from pano_dataset.hashing import json_sha256
from pano_dataset.paths import cache_dir
from pano_dataset.sim.actions import ACTION_NAMES
from pano_policy.policies.encoder import EncoderConfig
from pano_policy.policies.frames import EMBEDDINGS
from pano_policy.policies.loading import load_model, model_sha256
from pano_policy.training import cache, dagger, figures, metrics
from pano_policy.training.data import decoded, find_sources
from pano_policy.training.loop import (
    LR_SCHEDULES,
    Schedule,
    Trainer,
    accelerator_for,
    batches,
)
from pano_policy.training.presets import preset
from pano_policy.training.samples import (
    SPLITS,
    goal_view_rows,
    pair_examples,
    policy_examples,
)

TRAINING = "training.json"
METRICS = "metrics.json"
PAIR_KINDS = ["positive", "hard_negative", "easy_negative"]
EVAL_BATCH = 1024


def models_home() -> Path:
    """Where models go without ``--out``: ``$PANO_MODELS_HOME``, else ``<pano cache>/models``
    (``~/.cache/pano/models``), apart from the datasets."""
    import os

    return Path(os.environ.get("PANO_MODELS_HOME") or cache_dir() / "models")


def model_name(env: str, type_name: str, variant: str | None = None, split: str = "goal"
               ) -> str:
    """A model folder's name: ``<env>-<type>[-<variant>][-paper-split]`` (the default
    policy variant, 5h8g, is left out)."""
    from pano_policy.policies.pano_nav.configuration_pano_nav import DEFAULT_VARIANT

    name = f"{env}-{type_name}"
    name += "" if variant in (None, DEFAULT_VARIANT) else f"-{variant}"
    return name + ("-paper-split" if split == "paper" else "")


@dataclass(frozen=True)
class Request:
    """One ``pano-policy train`` call."""

    model: str
    env: str
    data: Path
    out: Path
    preset: str = "default"
    variant: str | None = None
    split: str = "goal"
    epochs: int | None = None
    batch_size: int | None = None
    learning_rate: float | None = None
    lr_schedule: str | None = None
    seed: int = 0
    device: str = "auto"
    progress: bool = True
    autoencoder: Path | None = None
    encoder_layers: int | None = None
    compression: int | None = None
    dagger: tuple[Path, ...] = ()
    """Visits folders (``training.dagger``) whose labelled states join the policy's training
    split; ``pipelines/dagger.py`` makes them."""
    command: str = field(default_factory=lambda: shlex.join([Path(sys.argv[0]).name,
                                                             *sys.argv[1:]]))
    """The command line recorded in the model card; ``pano-policy`` passes the one it ran, a
    library caller gets its own process's."""

    def check(self) -> None:
        """Refuse bad values before any work."""
        preset(self.preset)
        if self.split not in SPLITS:
            raise PanoError(f"unknown split {self.split!r}; choose one of {', '.join(SPLITS)}")
        for name in ("epochs", "batch_size", "encoder_layers", "compression"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise PanoError(f"--{name.replace('_', '-')} must be at least 1, got {value}")
        if self.batch_size == 1:
            raise PanoError("--batch-size must be at least 2 (BatchNorm)")
        if self.learning_rate is not None and not self.learning_rate > 0:
            raise PanoError(f"--lr must be positive, got {self.learning_rate}")
        if self.lr_schedule is not None and self.lr_schedule not in LR_SCHEDULES:
            raise PanoError(f"unknown --lr-schedule {self.lr_schedule!r}; choose one of "
                            f"{', '.join(LR_SCHEDULES)}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise PanoError(f"--device must be auto, cpu or cuda, got {self.device!r}")
        from pano_policy.policies.pano_nav.configuration_pano_nav import VARIANTS

        if self.variant is not None and self.variant not in VARIANTS:
            raise PanoError(f"unknown variant {self.variant!r}; choose one of "
                            f"{', '.join(VARIANTS)}")
        if self.device == "cuda" and not torch.cuda.is_available():
            raise PanoError("--device cuda: no GPU here (use --device auto or cpu)")

    def schedule(self, stage: str) -> Schedule:
        p = preset(self.preset)
        s = getattr(p, stage)
        return Schedule(self.epochs or s.epochs, self.batch_size or s.batch_size,
                        self.learning_rate or p.learning_rate, self.seed,
                        self.lr_schedule or s.lr_schedule)


TASKS: dict[str, type[Task]] = {}


def register_task(cls):
    TASKS[cls.model] = cls
    return cls


def load_autoencoder(folder: Path):
    """The trained autoencoder in ``folder`` (type checked) and its hash."""
    return load_model(folder, "pano_autoencoder"), model_sha256(folder)


class Task:
    """One model's training; subclasses say what it needs and how it learns."""

    model: str
    type_name: str
    kinds: list[str]
    stage: str
    score: str
    higher_is_better: bool

    def __init__(self, request: Request):
        self.request = request
        self.sources = find_sources(request.data, request.env, self.kinds)
        self.schedule = request.schedule(self.stage)
        self.prefix = next(iter(self.sources.values())).repo_id.split("/")[0]

    @property
    def resolution(self) -> int:
        return next(iter(self.sources.values())).resolution

    def name(self) -> str:
        return model_name(self.request.env, self.type_name, split=self.request.split)

    @property
    def folder(self) -> Path:
        return self.request.out / self.prefix / self.name()

    def record(self) -> dict:
        """Everything the model depends on: its hash decides "up to date"."""
        return {"type": self.type_name, "config": self.config_dict(),
                "schedule": self.schedule.describe(), "split": self.request.split,
                "datasets": {k: s.describe() for k, s in self.sources.items()}}

    def config_dict(self) -> dict:
        raise NotImplementedError

    def build(self):
        """A fresh model (its weights seeded)."""
        raise NotImplementedError

    def run(self) -> Path:
        """Train (or resume) and write the model folder; under several processes each trains
        its share and the main process alone writes and prints."""
        acc = accelerator_for(self.request.device)
        record = self.record()
        digest = json_sha256(record)
        done = self.folder / TRAINING
        if done.is_file() and json.loads(done.read_text()).get("sha256") == digest:
            if acc.is_main_process:
                print(f"{self.folder}: up to date")
            return self.folder
        if self.schedule.batch_size < 2 * acc.num_processes:
            raise PanoError(f"--batch-size {self.schedule.batch_size} is split over "
                            f"{acc.num_processes} processes: it must be at least "
                            f"{2 * acc.num_processes} (two examples each, for BatchNorm)")
        # a constant schedule's work folder is the same for any number of epochs: a longer
        # run resumes
        key = json_sha256({**record, "schedule": self.schedule.work_key()})
        work = self.request.out / ".work" / self.prefix / f"{self.name()}-{key[:12]}"
        torch.manual_seed(self.schedule.seed)
        model = self.build()
        trainer = Trainer(model, self.params(model), self.schedule, work, acc, self.score,
                          self.higher_is_better)
        if trainer.resume() and acc.is_main_process:
            print(f"{self.name()}: resuming after epoch {len(trainer.history)} ({work})")
        history = trainer.fit(self.train_batches, self.steps(), self.evaluate,
                              self.request.progress)
        if acc.is_main_process:
            model.load_state_dict(trainer.best_state())
            model.eval()
            self.write(model, history, trainer.best(),
                       {**record, "sha256": digest, "command": self.request.command,
                        "processes": acc.num_processes})
            shutil.rmtree(work, ignore_errors=True)
        acc.wait_for_everyone()  # the folder is whole before any process reads it (--model all)
        return self.folder

    def params(self, model):
        return model.parameters()

    def steps(self) -> int:
        raise NotImplementedError

    def train_batches(self, rng: np.random.Generator, rank: int, world: int):
        raise NotImplementedError

    def evaluate(self, model) -> dict:
        raise NotImplementedError

    def report(self, model, folder: Path) -> dict:
        """The test metrics and their pictures, written into ``folder``."""
        raise NotImplementedError

    def write(self, model, history: list[dict], best: dict, record: dict) -> None:
        from pano_policy.training.card import model_card

        final = self.folder
        tmp = partial_path(final)
        shutil.rmtree(tmp, ignore_errors=True)
        model.save_pretrained(tmp)
        pre, post = self.processors(model)
        pre.save_pretrained(tmp)
        post.save_pretrained(tmp)
        figures.training_curve(history, tmp / "training_curve.png",
                               f"{self.name()} ({self.request.split} split)")
        report = {"best_epoch": best["epoch"], **self.report(model, tmp)}
        (tmp / METRICS).write_text(json.dumps({"test": report, "history": history}, indent=1))
        (tmp / TRAINING).write_text(json.dumps(record, indent=1, sort_keys=True))
        (tmp / "README.md").write_text(model_card(self, record, report))
        final.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(final, ignore_errors=True)
        tmp.replace(final)
        print(f"{final}: written (best epoch {best['epoch']}: "
              + ", ".join(f"{k} {v:.4f}" for k, v in report.items() if isinstance(v, float))
              + ")")

    def processors(self, model):
        from lerobot.policies.factory import make_pre_post_processors

        return make_pre_post_processors(model.config)


@register_task
class AutoencoderTask(Task):
    """The RGBD autoencoder on the ``<env>-autoencoder`` views; best = least test MSE."""

    model = "autoencoder"
    type_name = "pano_autoencoder"
    kinds = ["autoencoder"]
    stage = "autoencoder"
    score = "test_loss"
    higher_is_better = False

    def __init__(self, request: Request):
        super().__init__(request)
        self.encoder = encoder_config(
            self.resolution, request.encoder_layers or preset(request.preset).encoder_layers,
            request.compression)

    def config_dict(self) -> dict:
        return {"encoder": asdict(self.encoder)}

    def build(self):
        from pano_policy.policies.pano_autoencoder.modeling_pano_autoencoder import (
            PanoAutoencoderConfig,
            PanoAutoencoderPolicy,
        )

        config = PanoAutoencoderConfig(encoder=self.encoder, device="cpu",
                                       learning_rate=self.schedule.learning_rate)
        return PanoAutoencoderPolicy(config)

    @property
    def frames(self):
        if not hasattr(self, "_frames"):
            self._frames = decoded(self.sources["autoencoder"], self.request.progress)
            n_train = self._train_frames()
            self._train = np.arange(n_train)
            self._test = np.arange(n_train, len(self._frames.rgb))
        return self._frames

    def _train_frames(self) -> int:
        eps = self.sources["autoencoder"].episodes()
        train = eps["split"] == "train"
        return int(eps["num_frames"][train].sum())

    def batch(self, rows: np.ndarray) -> dict:
        rows = np.sort(rows)  # memory-mapped reads in file order
        return {RGB: torch.from_numpy(self.frames.rgb[rows]),
                DEPTH: torch.from_numpy(self.frames.depth[rows].astype(np.int32))}

    def steps(self) -> int:
        self.frames  # noqa: B018 - decode before the first epoch's bar, on every process
        return -(-len(self._train) // self.schedule.batch_size)

    def train_batches(self, rng, rank, world):
        self.frames  # noqa: B018
        for rows in batches(self._train, self.schedule.batch_size, rng, world):
            yield self.batch(rows[rank::world])

    def _reconstructions(self, model, rows: np.ndarray):
        b = self.batch(rows)
        x = model.inputs(b)
        return x, model.reconstruct(x)

    def evaluate(self, model) -> dict:
        self.frames  # noqa: B018
        total = 0.0
        for at in range(0, len(self._test), EVAL_BATCH):
            x, y = self._reconstructions(model, self._test[at:at + EVAL_BATCH])
            total += torch.nn.functional.mse_loss(y, x, reduction="sum").item() / x[0].numel()
        return {"test_loss": total / max(len(self._test), 1)}

    def report(self, model, folder: Path) -> dict:
        with torch.no_grad():
            mse = self.evaluate(model)["test_loss"]
            pick = self._test[np.linspace(0, len(self._test) - 1, 8).astype(int)]
            x, y = self._reconstructions(model, pick)
        figures.reconstruction_grid(x.cpu().numpy(), y.cpu().numpy(),
                                    folder / "reconstructions.png",
                                    f"{self.name()}: test views (top) and reconstructions")
        return {"test_mse": mse, "test_psnr_db": metrics.psnr(mse),
                "test_views": int(len(self._test)),
                "embedding_dim": self.encoder.embedding_dim,
                "latent_shape": [self.encoder.latent_channels, self.encoder.latent_side,
                                 self.encoder.latent_side]}


def encoder_config(resolution: int, layers: int, compression: int | None = None
                   ) -> EncoderConfig:
    """The encoder for the datasets' resolution (the paper's 64× compression unless given);
    a clear error where the shape cannot fit."""
    shape = {"num_layers": layers} | ({"compression": compression} if compression else {})
    try:
        return EncoderConfig(resolution=resolution, **shape)
    except ValueError as exc:
        raise PanoError(f"{exc} (the datasets are {resolution}²)") from exc


class EmbeddingTask(Task):
    """A model trained on the autoencoder's embeddings (cached), with the encoder inside."""

    def __init__(self, request: Request):
        super().__init__(request)
        folder = request.autoencoder or (request.out / self.prefix /
                                         f"{request.env}-pano_autoencoder")
        if not (folder / "config.json").is_file():
            raise PanoError(f"{folder}: no trained autoencoder; train it first with "
                            f"pano-policy train --model autoencoder --env {request.env}")
        self.autoencoder, self.autoencoder_sha256 = load_autoencoder(folder)
        self.autoencoder_folder = folder
        enc = self.autoencoder.config.encoder
        if enc.resolution != self.resolution:
            raise PanoError(f"{folder}: the autoencoder takes {enc.resolution}² images, the "
                            f"datasets are {self.resolution}²")
        trained_env = json.loads((folder / TRAINING).read_text())["datasets"]["autoencoder"]
        if not trained_env["repo_id"].endswith(f"/{request.env}-autoencoder"):
            raise PanoError(f"{folder}: an autoencoder of {trained_env['repo_id']}, not of "
                            f"the {request.env} datasets")

    def record(self) -> dict:
        return {**super().record(), "autoencoder_sha256": self.autoencoder_sha256}

    def config_dict(self) -> dict:
        from draccus import encode

        return encode(self.config)

    @property
    def tables(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The embeddings of the examples' frames (``kinds[0]``) and of the goal views, as
        tensors over the memory-mapped caches."""
        if not hasattr(self, "_tables"):
            self._tables = tuple(torch.from_numpy(self.embeddings(kind))
                                 for kind in (self.kinds[0], "panoramas"))
        return self._tables

    def embeddings(self, kind: str) -> np.ndarray:
        return cache.embeddings(self.sources[kind], self.autoencoder.encoder,
                                self.autoencoder_sha256, self.request.progress)

    def build(self):
        model = self.new_model()
        model.encoder.load_state_dict(self.autoencoder.encoder.state_dict())
        return model

    def params(self, model):
        return model.get_optim_params()

    def steps(self) -> int:
        self.tables  # noqa: B018 - embed before the first epoch, on every process
        return -(-len(self.examples.train) // self.schedule.batch_size)

    roll_goals = True
    """Train on panoramas rolled to a random first view (``Examples.gather``)."""

    def inputs(self, rows: np.ndarray, roll: np.ndarray | None = None) -> torch.Tensor:
        return self.examples.gather(rows, *self.tables, roll=roll)

    def train_batches(self, rng, rank, world):
        views = self.examples.goals.shape[1]
        for rows in batches(self.examples.train, self.schedule.batch_size, rng, world):
            # drawn for the whole batch: each example is rolled as in a single process
            roll = rng.integers(0, views, len(rows)) if self.roll_goals else None
            share = slice(rank, None, world)
            yield self.batch(rows[share], None if roll is None else roll[share])

    def predict(self, model, rows: np.ndarray) -> tuple[float, np.ndarray]:
        """Test loss (mean) and the softmax outputs of the examples ``rows``."""
        total, out = 0.0, []
        device = next(model.parameters()).device
        for at in range(0, len(rows), EVAL_BATCH):
            chunk = rows[at:at + EVAL_BATCH]
            logits = model.logits(self.inputs(chunk).to(device)).cpu()
            total += torch.nn.functional.cross_entropy(
                logits, torch.from_numpy(self.examples.labels[chunk]), reduction="sum").item()
            out.append(logits.softmax(-1).numpy())
        return total / max(len(rows), 1), np.concatenate(out)


@register_task
class NavTask(EmbeddingTask):
    """The navigation policy on ``<env>-trajectories``; best = highest test accuracy."""

    model = "nav"
    type_name = "pano_nav"
    kinds = ["trajectories", "panoramas"]
    stage = "nav"
    score = "test_accuracy"
    higher_is_better = True

    def __init__(self, request: Request):
        super().__init__(request)
        from pano_policy.policies.pano_nav.configuration_pano_nav import DEFAULT_VARIANT

        self.variant = request.variant or DEFAULT_VARIANT
        self.config = self.new_config()
        self.examples = policy_examples(self.sources["trajectories"], self.sources["panoramas"],
                                        self.config.offsets, self.config.goal_views,
                                        self.config.predict_done, request.split, request.seed)
        self.visits = [dagger.load(folder, self.autoencoder_sha256) for folder in request.dagger]
        goal_rows = goal_view_rows(self.sources["panoramas"])
        first = self.sources["trajectories"].frames
        for visits in self.visits:
            self.examples = self.examples.with_training(visits.examples(
                goal_rows, self.config.offsets, self.config.goal_views, self.config.predict_done,
                first))
            first += len(visits.labels)

    def record(self) -> dict:
        extra = {"dagger": [v.meta for v in self.visits]} if self.visits else {}
        return {**super().record(), **extra}

    def embeddings(self, kind: str) -> np.ndarray:
        """The trajectories' embeddings, with every DAgger round's visits joined after them."""
        table = super().embeddings(kind)
        if kind != "trajectories" or not self.visits:
            return table
        return np.concatenate([table, *(v.embeddings for v in self.visits)])

    def name(self) -> str:
        return model_name(self.request.env, self.type_name, self.variant, self.request.split)

    def new_config(self):
        from pano_policy.policies.pano_nav.configuration_pano_nav import PanoNavConfig

        return PanoNavConfig.for_variant(
            self.variant, encoder=self.autoencoder.config.encoder, device="cpu",
            learning_rate=self.schedule.learning_rate,
            autoencoder_sha256=self.autoencoder_sha256)

    def new_model(self):
        from pano_policy.policies.pano_nav.modeling_pano_nav import PanoNavPolicy

        return PanoNavPolicy(self.config)

    @property
    def classes(self) -> list[str]:
        return ACTION_NAMES[: self.config.outputs]

    def batch(self, rows: np.ndarray, roll: np.ndarray | None = None) -> dict:
        onehot = np.eye(len(ACTION_NAMES), dtype=np.float32)[self.examples.labels[rows]]
        return {EMBEDDINGS: self.inputs(rows, roll), ACTION: torch.from_numpy(onehot)}

    def evaluate(self, model) -> dict:
        loss, probs = self.predict(model, self.examples.test)
        acc = float((probs.argmax(1) == self.examples.labels[self.examples.test]).mean())
        return {"test_loss": loss, "test_accuracy": acc}

    def report(self, model, folder: Path) -> dict:
        test = self.examples.test
        with torch.no_grad():
            _, probs = self.predict(model, test)
        labels = self.examples.labels[test]
        r = metrics.classification_report(labels, probs.argmax(1), self.classes)
        figures.confusion_figure(r["confusion"], self.classes, folder / "confusion.png",
                                 f"{self.name()}: test split ({self.request.split})")
        train_labels = self.examples.labels[self.examples.train]
        majority = int(np.bincount(train_labels, minlength=len(self.classes)).argmax())
        return {"test_accuracy": r["accuracy"], "test_examples": r["count"],
                "always_" + self.classes[majority]: float((labels == majority).mean()),
                "confusion": r["confusion"], "per_class": r["per_class"],
                "variant": self.variant}


@register_task
class GoalCheckerTask(EmbeddingTask):
    """The goal checker on ``<env>-goal_pairs``; best = highest test accuracy."""

    model = "goal_checker"
    type_name = "pano_goal_checker"
    kinds = ["goal_pairs", "panoramas"]
    stage = "goal_checker"
    score = "test_accuracy"
    higher_is_better = True

    def __init__(self, request: Request):
        super().__init__(request)
        from pano_policy.policies.pano_goal_checker.configuration_pano_goal_checker import (
            PanoGoalCheckerConfig,
        )

        self.config = PanoGoalCheckerConfig(
            encoder=self.autoencoder.config.encoder, device="cpu",
            learning_rate=self.schedule.learning_rate,
            autoencoder_sha256=self.autoencoder_sha256)
        self.examples = pair_examples(self.sources["goal_pairs"], self.sources["panoramas"],
                                      request.split, request.seed)

    def new_model(self):
        from pano_policy.policies.pano_goal_checker.modeling_pano_goal_checker import (
            PanoGoalCheckerRewardModel,
        )

        return PanoGoalCheckerRewardModel(self.config)

    def batch(self, rows: np.ndarray, roll: np.ndarray | None = None) -> dict:
        reward = self.examples.labels[rows].astype(np.float32)[:, None]
        return {EMBEDDINGS: self.inputs(rows, roll), REWARD: torch.from_numpy(reward)}

    def evaluate(self, model) -> dict:
        loss, probs = self.predict(model, self.examples.test)
        pred = probs[:, 1] > self.config.threshold
        acc = float((pred == self.examples.labels[self.examples.test]).mean())
        return {"test_loss": loss, "test_accuracy": acc}

    def report(self, model, folder: Path) -> dict:
        test = self.examples.test
        with torch.no_grad():
            _, probs = self.predict(model, test)
        r = metrics.binary_report(self.examples.labels[test], probs[:, 1],
                                  self.examples.kinds[test], PAIR_KINDS, self.config.threshold)
        return {"test_accuracy": r["accuracy"], "test_precision": r["precision"],
                "test_recall": r["recall"], "test_examples": r["count"],
                "by_kind": r["by_kind"]}

    def processors(self, model):
        from lerobot.rewards.factory import make_reward_pre_post_processors

        return make_reward_pre_post_processors(model.config)


ORDER = ["autoencoder", "nav", "goal_checker"]
MODELS = [*ORDER, "all"]


def train(request: Request) -> list[Path]:
    """Train ``request.model`` (or all three in order) and return the model folders."""
    request.check()
    if request.model not in MODELS:
        raise PanoError(f"unknown model {request.model!r}; choose one of {', '.join(MODELS)}")
    order = ORDER if request.model == "all" else [request.model]
    if request.variant is not None and "nav" not in order:
        raise PanoError("--variant applies to --model nav (or all)")
    if (request.encoder_layers or request.compression) and "autoencoder" not in order:
        raise PanoError("--encoder-layers and --compression shape the autoencoder (--model "
                        "autoencoder or all); the policy and goal checker take its encoder")
    if request.model != "all":
        return [TASKS[request.model](request).run()]
    done: list[Path] = []
    for model in order:  # the autoencoder must exist before the others look for it
        done.append(TASKS[model](request).run())
    return done

