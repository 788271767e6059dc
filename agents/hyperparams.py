"""Hyperparameters of the RL agents, in the RL Zoo's YAML convention.

A file holds one algorithm's settings per environment; the top-level key is the env id, the
values are Stable-Baselines3 constructor kwargs plus the keys RL Zoo's loader consumes itself
(as in RL Zoo's ``hyperparams/*.yml``), so the same file also runs with
``python -m rl_zoo3.train --algo sac --env FlexCapture-v0 --gym-packages flexcapture_env
--conf-file configs/agents/sac.yaml``::

    FlexCapture-v0:
      n_timesteps: !!float 1e5        # default of --timesteps
      policy: MlpPolicy
      policy_kwargs: "dict(net_arch=[256, 256], log_std_init=-2)"   # a string or a mapping
      normalize: "dict(norm_obs=True, norm_reward=False)"           # bool, string or mapping
      n_envs: 1
      noise_type: normal               # TD3/SAC action noise: normal | ornstein-uhlenbeck
      noise_std: 0.1
      env_kwargs: {}                   # gym.make kwargs (e.g. action_mode: torque)
      callback:                        # RL Zoo's callback list: dotted class path -> kwargs
        - agents.residual.ResidualStart:   # only acts when the env's action_mode is "residual"
            zero_init_actor: true          # initial action ~ 0 = the computed-torque baseline
            log_std_init: -2.0             # SAC/PPO: initial exploration std (exp) of the residual
            actor_burn_in_steps: 5000      # gradient steps of the critic alone before the actor moves
      learning_rate: !!float 3e-4      # "lin_3e-4": linear decay to 0 (RL Zoo)
      ...                              # any other kwarg of the SB3 algorithm

    flexcapture_train:                 # flexcapture train's schedule (RL Zoo ignores this section;
      FlexCapture-v0:                  #   it has --eval-freq, --eval-episodes, --save-freq)
        eval_freq: 10000
        eval_episodes: 10
        checkpoint_freq: 10000

``flexcapture train`` reads the ``ResidualStart`` entry as its residual settings (and builds any
other ``callback`` entry by its dotted path, as RL Zoo does); a ``residual:`` mapping with the
same three keys in the env's section (older files, ``--params residual:{...}``) is still read,
and a ``--params residual:{...}`` override replaces the file's settings.

``policy_kwargs`` strings are parsed, not executed: only literals, ``dict(...)``, lists, tuples
and the names of torch activation functions (``nn.ReLU``, ``th.nn.Tanh``, ``"ReLU"``) are allowed.

Names are resolved like ``flexcapture_env.config``'s: an existing path is used as is; a bare name
(``sac`` or ``sac.yaml``), or a path ending in ``configs/agents/<name>.yaml`` that does not exist
from the current directory, is looked up in the packaged ``flexcapture_env.configs/agents``
(``importlib.resources``), with a fallback to the source tree's ``configs/agents``.
"""
from __future__ import annotations

import ast
import copy
import importlib.resources
import inspect
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from flexcapture_env.naming import did_you_mean, quote_with_hints

#: the algorithms of ``flexcapture train --algo``
ALGOS = ("sac", "td3", "ppo")
OFF_POLICY = ("sac", "td3")
#: sub-directory of the config package holding the agent YAML files
AGENTS_SUBDIR = "agents"
CONFIG_PACKAGE = "flexcapture_env.configs"
SOURCE_TREE_AGENTS_DIR = Path(__file__).resolve().parent.parent / "configs" / AGENTS_SUBDIR
#: keys consumed by the training script (everything else goes to the SB3 constructor)
SCRIPT_KEYS = ("n_timesteps", "policy", "policy_kwargs", "normalize", "n_envs", "noise_type", "noise_std",
               "env_kwargs", "callback", "residual", "eval_freq", "eval_episodes", "checkpoint_freq")
#: top-level section of the run schedule (per env id), which RL Zoo's loader does not read
RUN_SECTION = "flexcapture_train"
RUN_KEYS = ("eval_freq", "eval_episodes", "checkpoint_freq")
#: the ``callback`` entry that carries the residual start (``agents.residual.ResidualStart``)
RESIDUAL_CALLBACK = "agents.residual.ResidualStart"
#: SB3 kwargs the training script sets itself (an error in a hyperparameter file)
SCRIPT_SET = ("action_noise", "tensorboard_log", "seed", "verbose", "device", "_init_setup_model")
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")
RESIDUAL_KEYS = ("zero_init_actor", "log_std_init", "actor_burn_in_steps")


def algo_class(algo: str):
    """The SB3 class of ``algo`` (ValueError for an unknown one)."""
    algo = check_algo(algo)
    import stable_baselines3 as sb3

    return {"sac": sb3.SAC, "td3": sb3.TD3, "ppo": sb3.PPO}[algo]


def check_algo(algo: str) -> str:
    key = str(algo).lower()
    if key not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}{did_you_mean(key, ALGOS)}; choose one of {', '.join(ALGOS)}")
    return key


# ------------------------------------------------------------------------------ files
def agents_config_dir():
    """The directory (a Traversable) of the shipped agent YAML files."""
    try:
        directory = importlib.resources.files(CONFIG_PACKAGE) / AGENTS_SUBDIR
        if directory.is_dir():
            return directory
    except ModuleNotFoundError:
        pass
    return SOURCE_TREE_AGENTS_DIR


def available_hyperparams() -> tuple[str, ...]:
    directory = agents_config_dir()
    if not directory.is_dir():
        return ()
    return tuple(sorted(e.name.rsplit(".", 1)[0] for e in directory.iterdir()
                        if e.is_file() and e.name.endswith((".yaml", ".yml"))))


def resolve_hyperparams_path(spec: str | Path | None, algo: str) -> Path:
    """The YAML file for ``spec`` (None: the shipped ``<algo>.yaml``); FileNotFoundError if none."""
    if spec is None:
        spec = algo
    path = Path(spec)
    if path.is_file():
        return path
    name = path.name.rsplit(".", 1)[0] if path.suffix in (".yaml", ".yml") else path.name
    shipped_like = len(path.parts) == 1 or path.parent.parts[-2:] == ("configs", AGENTS_SUBDIR)
    if shipped_like:
        directory = agents_config_dir()
        for suffix in (".yaml", ".yml"):
            resource = directory / f"{name}{suffix}"
            if resource.is_file():
                return Path(str(resource))
    available = ", ".join(available_hyperparams()) or "(none found)"
    raise FileNotFoundError(f"hyperparameter file {str(spec)!r} not found; shipped ones: {available} "
                            f"(or pass a path to a .yaml file)")


def strip_module(env_id: str) -> str:
    """``"flexcapture_env:FlexCapture-v0"`` -> ``"FlexCapture-v0"``."""
    return env_id.split(":", 1)[1] if ":" in env_id else env_id


def load_hyperparams(path: str | Path, env_id: str) -> dict[str, Any]:
    """The raw hyperparameter dict of ``env_id`` in the YAML file ``path``."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"{path}: not valid YAML: {str(err).splitlines()[0]}") from None
    if not isinstance(data, Mapping) or not data:
        raise ValueError(f"{path}: expected a mapping of env id -> hyperparameters")
    key = env_id if env_id in data else strip_module(env_id)
    if key not in data or key == RUN_SECTION:
        envs = [str(k) for k in data if k != RUN_SECTION]
        raise ValueError(f"{path}: no hyperparameters for env {env_id!r}; it has: {', '.join(envs)}")
    hp = data[key]
    if hp is None:
        hp = {}
    if not isinstance(hp, Mapping):
        raise ValueError(f"{path}: {key}: expected a mapping of hyperparameters, got {type(hp).__name__}")
    hp = copy.deepcopy(dict(hp))
    section = data.get(RUN_SECTION) or {}
    if not isinstance(section, Mapping):
        raise ValueError(f"{path}: {RUN_SECTION}: expected a mapping of env id -> {', '.join(RUN_KEYS)}")
    schedule = section.get(key) or {}
    if not isinstance(schedule, Mapping):
        raise ValueError(f"{path}: {RUN_SECTION}.{key}: expected a mapping with keys {', '.join(RUN_KEYS)}")
    unknown = [k for k in schedule if k not in RUN_KEYS]
    if unknown:
        raise ValueError(f"{path}: {RUN_SECTION}.{key}: unknown key(s) {quote_with_hints(unknown, RUN_KEYS)}; "
                         f"valid: {', '.join(RUN_KEYS)}")
    twice = [k for k in schedule if k in hp]
    if twice:
        raise ValueError(f"{path}: {', '.join(twice)} set both in {key} and in {RUN_SECTION}.{key}; keep one")
    hp.update(copy.deepcopy(dict(schedule)))
    return hp


_YAML11_MISSED_FLOAT = re.compile(r"[-+]?([0-9]+(\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+")


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["learning_starts:100", "policy_kwargs:dict(net_arch=[16])"]`` -> a dict (values as YAML)."""
    out: dict[str, Any] = {}
    for item in items or ():
        if ":" not in item:
            raise ValueError(f"override {item!r}: expected key:value (e.g. learning_rate:0.001)")
        key, value = item.split(":", 1)
        key = key.strip()
        if not key:
            raise ValueError(f"override {item!r}: empty key")
        try:
            out[key] = yaml.safe_load(value) if value.strip() else None
        except yaml.YAMLError:
            out[key] = value
        if isinstance(out[key], str) and _YAML11_MISSED_FLOAT.fullmatch(out[key].strip()):
            out[key] = float(out[key])  # YAML 1.1 reads "1e-4" (no dot) as a string
    return out


# ------------------------------------------------------------------------------ parsing values
_ALLOWED_CALLS = {"dict": dict, "list": list, "tuple": tuple}


def _activation(name: str):
    import torch.nn as nn

    base = name.split(".")[-1]
    cls = getattr(nn, base, None)
    if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
        raise ValueError(f"unknown activation function {name!r} (use a torch.nn name, e.g. nn.ReLU)")
    return cls


def safe_eval(text: str, what: str = "value") -> Any:
    """Evaluate a Python literal expression with ``dict(...)`` calls and ``nn.X`` names, no code."""
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as err:
        raise ValueError(f"{what} {text!r}: not a valid expression ({err.msg})") from None

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, (ast.List, ast.Tuple)):
            items = [ev(e) for e in node.elts]
            return items if isinstance(node, ast.List) else tuple(items)
        if isinstance(node, ast.Dict):
            return {ev(k): ev(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else +v
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _ALLOWED_CALLS:
            args = [ev(a) for a in node.args]
            kwargs = {k.arg: ev(k.value) for k in node.keywords}
            return _ALLOWED_CALLS[node.func.id](*args, **kwargs)
        if isinstance(node, (ast.Attribute, ast.Name)):
            dotted = ast.unparse(node)
            if dotted in ("True", "False", "None"):
                return {"True": True, "False": False, "None": None}[dotted]
            root = dotted.split(".")[0]
            if root in ("nn", "th", "torch"):
                return _activation(dotted)
        raise ValueError(f"{what} {text!r}: {ast.unparse(node)!r} is not allowed (literals, dict(...), "
                         f"lists and nn.<Activation> only)")

    return ev(tree)


def parse_policy_kwargs(value: Any) -> dict[str, Any]:
    """``policy_kwargs`` from a string or a mapping; activation names become torch classes."""
    if value is None:
        return {}
    if isinstance(value, str):
        value = safe_eval(value, "policy_kwargs")
    if not isinstance(value, Mapping):
        raise ValueError(f"policy_kwargs must be a mapping or a 'dict(...)' string, got {value!r}")
    out = dict(value)
    if isinstance(out.get("activation_fn"), str):
        out["activation_fn"] = _activation(out["activation_fn"])
    return out


def parse_normalize(value: Any, gamma: float | None = None) -> dict[str, Any] | None:
    """``normalize`` -> VecNormalize kwargs, or None for no normalisation."""
    if value is None or value is False:
        return None
    if value is True:
        kwargs: dict[str, Any] = {}
    elif isinstance(value, str):
        parsed = safe_eval(value, "normalize")
        if isinstance(parsed, bool):
            return parse_normalize(parsed, gamma)
        kwargs = dict(parsed) if isinstance(parsed, Mapping) else None
        if kwargs is None:
            raise ValueError(f"normalize must be a bool or a dict of VecNormalize kwargs, got {value!r}")
    elif isinstance(value, Mapping):
        kwargs = dict(value)
    else:
        raise ValueError(f"normalize must be a bool or a dict of VecNormalize kwargs, got {value!r}")
    valid = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon", "norm_obs_keys")
    unknown = [k for k in kwargs if k not in valid]
    if unknown:
        raise ValueError(f"normalize: unknown VecNormalize kwarg(s) {unknown}; valid: {', '.join(valid)}")
    if gamma is not None:
        kwargs.setdefault("gamma", gamma)
    return kwargs


def linear_schedule(initial: float):
    """RL Zoo's ``lin_<value>``: decays linearly from ``initial`` to 0 over the run."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def _schedule(value: Any, key: str):
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            return linear_schedule(float(value[4:]))
        except ValueError:
            raise ValueError(f"{key}: bad linear schedule {value!r} (expected lin_<float>)") from None
    return value


# ------------------------------------------------------------------------------ the result
@dataclass
class ResidualSettings:
    zero_init_actor: bool = True
    log_std_init: float | None = None
    actor_burn_in_steps: int = 0

    @classmethod
    def parse(cls, value: Any, where: str = "residual") -> ResidualSettings:
        """Validated settings from a mapping with ``RESIDUAL_KEYS`` (None: the defaults);
        ``where`` names the source in error messages."""
        if value is None:
            return cls()
        if not isinstance(value, Mapping):
            raise ValueError(f"{where} must be a mapping with keys {', '.join(RESIDUAL_KEYS)}, got {value!r}")
        unknown = [k for k in value if k not in RESIDUAL_KEYS]
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {quote_with_hints(unknown, RESIDUAL_KEYS)}; "
                             f"valid: {', '.join(RESIDUAL_KEYS)}")
        s = cls(**value)
        if not isinstance(s.zero_init_actor, bool):
            raise ValueError(f"{where}.zero_init_actor must be true or false, got {s.zero_init_actor!r}")
        if s.log_std_init is not None:
            s.log_std_init = float(s.log_std_init)
        if not (isinstance(s.actor_burn_in_steps, int) and s.actor_burn_in_steps >= 0):
            raise ValueError(f"{where}.actor_burn_in_steps must be an integer >= 0, got {s.actor_burn_in_steps!r}")
        return s


def parse_callbacks(value: Any) -> list[tuple[str, dict[str, Any]]]:
    """RL Zoo's ``callback`` value -> ``[(dotted class path, kwargs), ...]``.

    Accepted as RL Zoo's ``rl_zoo3.utils.get_callback_list`` does: a dotted path, a one-key
    mapping ``{path: kwargs}``, or a list of those.
    """
    if value is None:
        return []
    items = value if isinstance(value, list) else [value]
    out = []
    for item in items:
        if isinstance(item, str):
            name, kwargs = item, {}
        elif isinstance(item, Mapping) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
            kwargs = {} if kwargs is None else kwargs
        else:
            raise ValueError(f"callback: expected a dotted class path or a one-key mapping {{path: kwargs}}, "
                             f"got {item!r} (check the indentation)")
        if not (isinstance(name, str) and "." in name):
            raise ValueError(f"callback: {name!r} is not a dotted class path (e.g. {RESIDUAL_CALLBACK})")
        if not isinstance(kwargs, Mapping):
            raise ValueError(f"callback {name}: expected a mapping of keyword arguments, got {kwargs!r}")
        out.append((name, dict(kwargs)))
    return out


def _residual_and_callbacks(hp: Mapping[str, Any], overrides: Mapping[str, Any]
                            ) -> tuple[ResidualSettings, list[tuple[str, dict[str, Any]]]]:
    """The residual settings (``--params residual:`` > the ``ResidualStart`` callback entry > a
    ``residual:`` key) and the other callback entries."""
    callbacks = parse_callbacks(overrides["callback"] if "callback" in overrides else hp.get("callback"))
    entries = [kw for name, kw in callbacks if name == RESIDUAL_CALLBACK]
    others = [(name, kw) for name, kw in callbacks if name != RESIDUAL_CALLBACK]
    if len(entries) > 1:
        raise ValueError(f"callback: {RESIDUAL_CALLBACK} is listed {len(entries)} times; keep one")
    if "residual" in overrides:
        return ResidualSettings.parse(overrides["residual"]), others
    if entries and "residual" in hp:
        raise ValueError(f"the residual start is set twice (residual: and callback: {RESIDUAL_CALLBACK}); keep one")
    if entries:
        return ResidualSettings.parse(entries[0], where=RESIDUAL_CALLBACK), others
    return ResidualSettings.parse(hp.get("residual")), others


@dataclass
class AgentSpec:
    """Hyperparameters split into what the script uses and what SB3 gets."""

    algo: str
    raw: dict[str, Any]                 # as written (after overrides): goes to run.json
    n_timesteps: int | None
    policy: str
    policy_kwargs: dict[str, Any]
    normalize: dict[str, Any] | None
    n_envs: int
    noise_type: str | None
    noise_std: float
    env_kwargs: dict[str, Any]
    residual: ResidualSettings
    model_kwargs: dict[str, Any]        # the remaining SB3 constructor kwargs
    callbacks: list[tuple[str, dict[str, Any]]] = field(default_factory=list)  # other callback entries
    eval_freq: int | None = None
    eval_episodes: int | None = None
    checkpoint_freq: int | None = None


def build_spec(algo: str, hp: Mapping[str, Any], overrides: Mapping[str, Any] | None = None) -> AgentSpec:
    """Validate ``hp`` (+ ``overrides``) for ``algo``: unknown SB3 kwargs are one-line errors."""
    algo = check_algo(algo)
    raw = dict(hp)
    raw.update(overrides or {})
    rest = {k: v for k, v in raw.items() if k not in SCRIPT_KEYS}
    reserved = [k for k in rest if k in SCRIPT_SET]
    if reserved:
        raise ValueError(f"{algo}: {', '.join(map(repr, reserved))} is set by the training script, not the "
                         f"hyperparameter file")
    cls = algo_class(algo)
    valid = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "policy", "env")]
    unknown = [k for k in rest if k not in valid]
    if unknown:
        raise ValueError(f"{algo}: unknown hyperparameter(s) {quote_with_hints(unknown, valid + list(SCRIPT_KEYS))}")
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if key in rest:
            rest[key] = _schedule(rest[key], key)
    noise_type = raw.get("noise_type")
    if noise_type is not None and noise_type not in NOISE_TYPES:
        raise ValueError(f"noise_type must be one of {', '.join(NOISE_TYPES)}, got {noise_type!r}")
    if noise_type is not None and algo == "ppo":
        raise ValueError("noise_type: action noise is for the off-policy algorithms (sac, td3), not ppo")
    n_timesteps = raw.get("n_timesteps")
    if n_timesteps is not None:
        n_timesteps = _positive_int(n_timesteps, "n_timesteps")
    env_kwargs = raw.get("env_kwargs") or {}
    if not isinstance(env_kwargs, Mapping):
        raise ValueError(f"env_kwargs must be a mapping, got {env_kwargs!r}")
    residual, callbacks = _residual_and_callbacks(hp, overrides or {})
    policy = raw.get("policy", "MlpPolicy")
    if not isinstance(policy, str):
        raise ValueError(f"policy must be a policy name such as MlpPolicy, got {policy!r}")
    return AgentSpec(
        algo=algo, raw=raw, n_timesteps=n_timesteps, policy=policy,
        policy_kwargs=parse_policy_kwargs(raw.get("policy_kwargs")),
        normalize=parse_normalize(raw.get("normalize"), rest.get("gamma", 0.99)),
        n_envs=_positive_int(raw.get("n_envs", 1), "n_envs"),
        noise_type=noise_type, noise_std=float(raw.get("noise_std", 0.1)),
        env_kwargs=dict(env_kwargs), residual=residual, model_kwargs=rest, callbacks=callbacks,
        eval_freq=_optional_int(raw.get("eval_freq"), "eval_freq"),
        eval_episodes=_optional_int(raw.get("eval_episodes"), "eval_episodes"),
        checkpoint_freq=_optional_int(raw.get("checkpoint_freq"), "checkpoint_freq"),
    )


def _positive_int(value: Any, key: str) -> int:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{key} must be a positive integer, got {value!r}") from None
    if not (f >= 1 and f == int(f)):
        raise ValueError(f"{key} must be a positive integer, got {value!r}")
    return int(f)


def _optional_int(value: Any, key: str) -> int | None:
    return None if value is None else _positive_int(value, key)


def jsonable(value: Any) -> Any:
    """A JSON-friendly copy of a hyperparameter value (classes and callables by name)."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, type):
        return f"{value.__module__}.{value.__qualname__}"
    return repr(value)
